"""Message definitions (ros2msg text, RIHS01 hash) and CDR decoding without rclpy.

The type store is rosbags' ROS 2 Jazzy store, extended on demand with ``.msg`` files found
under the ament ``share/`` directories (AMENT_PREFIX_PATH or the venv's ``share/``) and with
the schemas embedded in a bag, so any bag written here can be decoded from itself.
"""
from __future__ import annotations

import importlib
import os
import re
import sys
from functools import lru_cache
from pathlib import Path
from typing import Any

from rosbags.typesys import Stores, get_typestore, get_types_from_msg
from rosbags.typesys.store import Typestore

from .errors import BagError

SEPARATOR = '=' * 80 + '\n'
# ROS 2 names (REP 144 style): package lower snake case, type CamelCase.
_TYPE_NAME = re.compile(r'^([a-z][a-z0-9_]*)/(msg)/([A-Z][A-Za-z0-9]*)$')


@lru_cache(maxsize=1)
def typestore() -> Typestore:
    """Return the process-wide store of message types (ROS 2 Jazzy + added ones)."""
    return get_typestore(Stores.ROS2_JAZZY)


def _share_dirs() -> list[Path]:
    dirs = [Path(p) / 'share' for p in os.environ.get('AMENT_PREFIX_PATH', '').split(os.pathsep)
            if p]
    dirs.append(Path(sys.prefix) / 'share')
    return dirs


def _register_from_share(msgtype: str, seen: set[str] | None = None) -> None:
    """Add ``msgtype`` (and what it uses) to the store from ``share/<pkg>/msg/<T>.msg``."""
    store = typestore()
    seen = seen if seen is not None else set()
    if msgtype in store.fielddefs or msgtype in seen:
        return
    seen.add(msgtype)
    pkg, _, name = msgtype.split('/')
    for share in _share_dirs():
        path = share / pkg / 'msg' / f'{name}.msg'
        if path.is_file():
            types = get_types_from_msg(path.read_text(encoding='utf8'), msgtype)
            store.register(types)
            return
    msg = f'no message definition for {msgtype!r} (not in the Jazzy store, no .msg file found)'
    raise BagError(msg)


def check_type_name(msgtype: str) -> tuple[str, str]:
    """Return (package, type) of a 'pkg/msg/Type' name or raise BagError (no lookup)."""
    m = _TYPE_NAME.match(msgtype) if isinstance(msgtype, str) else None
    if m is None:
        msg = f'message type must look like pkg/msg/Type, got {msgtype!r}'
        raise BagError(msg)
    return m.group(1), m.group(3)


@lru_cache(maxsize=1)
def _store_packages() -> frozenset[str]:
    return frozenset(name.split('/')[0] for name in typestore().fielddefs)


def known_message_package(pkg: str) -> bool:
    """Tell whether ``pkg`` is a message package: in the Jazzy store or with share/pkg/msg/.

    This is what decides whether a type name from a bag may be imported as an rclpy
    message class: a bag is untrusted input, and importing ``pkg.msg`` runs ``pkg``'s code.
    """
    if pkg in _store_packages():
        return True
    return any((share / pkg / 'msg').is_dir() for share in _share_dirs())


def ensure_type(msgtype: str) -> None:
    """Make ``msgtype`` ('pkg/msg/Type') known to the type store or raise BagError."""
    check_type_name(msgtype)
    _register_from_share(msgtype)


@lru_cache(maxsize=None)
def msgdef(msgtype: str) -> tuple[str, str]:
    """Return (ros2msg definition text with dependencies, RIHS01 hash) of ``msgtype``."""
    ensure_type(msgtype)
    store = typestore()
    try:
        text, _ = store.generate_msgdef(msgtype, ros_version=2)
    except Exception as exc:  # rosbags raises several types for unresolved fields
        msg = f'cannot build the definition of {msgtype!r}: {exc}'
        raise BagError(msg) from exc
    return text, store.hash_rihs01(msgtype)


def register_schema(msgtype: str, text: str) -> None:
    """Add a bag's embedded ros2msg schema (with its MSG: dependencies) to the store."""
    store = typestore()
    if msgtype in store.fielddefs:
        return
    types: dict[str, Any] = {}
    parts = text.split(SEPARATOR)
    types.update(get_types_from_msg(parts[0], msgtype))
    for part in parts[1:]:
        head, _, body = part.partition('\n')
        if head.startswith('MSG: '):
            name = head[5:].strip()
            if name.count('/') == 1:
                pkg, tname = name.split('/')
                name = f'{pkg}/msg/{tname}'
            types.update(get_types_from_msg(body, name))
    store.register({k: v for k, v in types.items() if k not in store.fielddefs})


def deserialize(data: bytes | memoryview, msgtype: str) -> Any:
    """Decode CDR bytes into a rosbags message object (attribute access like rclpy)."""
    return typestore().deserialize_cdr(data, msgtype)


def serialize(message: Any, msgtype: str) -> bytes:
    """Encode a rosbags message object to CDR bytes."""
    return bytes(typestore().serialize_cdr(message, msgtype))


def message_class(msgtype: str) -> type:
    """Import the rclpy message class of 'pkg/msg/Type' (for subscriptions/publishers).

    Only known message packages (see :func:`known_message_package`) are imported: a type
    name read from a bag never imports an arbitrary module.
    """
    pkg, name = check_type_name(msgtype)
    if not known_message_package(pkg):
        msg = (f'message type {msgtype!r}: {pkg!r} is not a known message package '
               f'(not in the ROS 2 Jazzy store, no share/{pkg}/msg/); not imported')
        raise BagError(msg)
    try:
        cls = getattr(importlib.import_module(f'{pkg}.msg'), name)
    except (ImportError, AttributeError) as exc:
        msg = f'cannot import the Python message class of {msgtype!r}: {exc}'
        raise BagError(msg) from exc
    if not isinstance(cls, type) or not hasattr(cls, '_TYPE_SUPPORT'):
        msg = f'{pkg}.msg.{name} is not a ROS message class'
        raise BagError(msg)
    return cls
