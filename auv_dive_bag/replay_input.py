"""The controller replay's inputs, read straight from the bag: wanted channels, used fields.

Replay needs a few numbers of each message (the odometry pose and twist, the command's
pitch torque, a set-point, a labelled array's names and values), not message objects.

* Records: :func:`raw_messages` walks the MCAP data section of a finished, undamaged bag
  chunk by chunk (each chunk's CRC checked) and touches only the message records of the
  wanted channels; anything it does not expect (an unfinished or damaged file, an
  unknown compression) makes it give up, and the caller reads the bag through
  :meth:`auv_dive_bag.reader.Bag.messages`, which yields the same messages (and handles
  damage). :func:`messages` does both.
* Fields: :func:`decoder` returns a function ``bytes -> fields`` per message type:
  direct little-endian CDR (XCDR1 alignment, as Fast DDS and rosbags write ROS 2
  messages) for ``nav_msgs/Odometry``, ``geometry_msgs/WrenchStamped``,
  ``std_msgs/Float64`` and ``std_msgs/Float64MultiArray`` when the bag's type hash (if
  it has one) is the Jazzy one; rosbags' deserializer for any other type, a big-endian
  or a malformed message. Both give the same fields (tested against rosbags and
  mcap-ros2).

Fields: Odometry ``(stamp_ns, frame_id, child_frame_id, (13 floats))`` (position, the
orientation quaternion x, y, z, w, twist linear, twist angular), WrenchStamped
``(stamp_ns, frame_id, torque_y)``, Float64 ``data``, Float64MultiArray ``(labels of
dim[0] split at ',' (() if none), data tuple)``.
"""
from __future__ import annotations

import struct
import zlib
from typing import Any, Callable, Iterable, Iterator

import lz4.frame        # mcap's dependencies, as zstandard
import zstandard

from .msgdefs import deserialize
from .reader import Bag

__all__ = ['ODOMETRY', 'WRENCH_STAMPED', 'FLOAT64', 'FLOAT64_MULTI_ARRAY', 'NotClean',
           'raw_messages', 'messages', 'decoder', 'FAST_TYPES', 'JAZZY_HASHES']

ODOMETRY = 'nav_msgs/msg/Odometry'
WRENCH_STAMPED = 'geometry_msgs/msg/WrenchStamped'
FLOAT64 = 'std_msgs/msg/Float64'
FLOAT64_MULTI_ARRAY = 'std_msgs/msg/Float64MultiArray'

_MAGIC = bytes([137, 77, 67, 65, 80, 48, 13, 10])
_OP_MESSAGE, _OP_CHUNK, _OP_DATA_END = 0x05, 0x06, 0x0F
_HEAD = struct.Struct('<BQ')            # record opcode, length
_CHUNK_HEAD = struct.Struct('<QQQII')   # start, end, uncompressed size, crc, compression len
_U64 = struct.Struct('<Q')
_MSG_CHANNEL = struct.Struct('<H')
_MSG_LOG_TIME = struct.Struct('<Q')
_MSG_DATA = 2 + 4 + 8 + 8               # channel id, sequence, log time, publish time

Raw = tuple[str, int, bytes]            # topic, log time ns, CDR bytes


class NotClean(Exception):
    """The fast record walk met something it does not handle; read the bag the safe way."""


# --- records ----------------------------------------------------------------------------

def _decompress(compression: str, data: bytes, size: int) -> bytes:
    if compression == '':
        return data
    if compression == 'zstd':
        return bytes(zstandard.decompress(data, size))
    if compression == 'lz4':
        return bytes(lz4.frame.decompress(data))
    msg = f'chunk compression {compression!r}'
    raise NotClean(msg)


def _chunk_messages(body: bytes, wanted: dict[int, str], out: list[Raw]) -> None:
    """Append the wanted messages of one chunk record body (CRC checked) to ``out``."""
    _, _, size, crc, clen = _CHUNK_HEAD.unpack_from(body, 0)
    pos = _CHUNK_HEAD.size
    compression = body[pos:pos + clen].decode()
    pos += clen
    (rlen,) = _U64.unpack_from(body, pos)
    pos += 8
    if pos + rlen > len(body):
        raise NotClean('chunk records run past the chunk')
    data = _decompress(compression, body[pos:pos + rlen], size)
    if len(data) != size or (crc and zlib.crc32(data) != crc):
        raise NotClean('chunk size or CRC mismatch')
    head, chan, logt = _HEAD.unpack_from, _MSG_CHANNEL.unpack_from, _MSG_LOG_TIME.unpack_from
    get = wanted.get
    pos, end = 0, len(data)
    append = out.append
    while pos < end:
        op, length = head(data, pos)
        start = pos + 9
        pos = start + length
        if op == _OP_MESSAGE:
            topic = get(chan(data, start)[0])
            if topic is not None:
                append((topic, logt(data, start + 6)[0], data[start + _MSG_DATA:pos]))
    if pos != end:
        raise NotClean('a record runs past the end of its chunk')


def raw_messages(bag: Bag, topics: Iterable[str]) -> list[Raw]:
    """Return (topic, log time ns, CDR bytes) of the topics' messages in file order.

    Only for a finished bag whose data section reads cleanly to its DataEnd record.

    Raises:
        NotClean: unfinished or damaged file, unknown compression (use ``bag.messages``).
    """
    if not bag.finished or bag.truncated:
        raise NotClean('unfinished or truncated bag')
    names = {bag.resolve(t) or t for t in topics}
    wanted = {cid: ch.topic for cid, ch in bag.scan.channels.items() if ch.topic in names}
    out: list[Raw] = []
    with open(bag.mcap_path, 'rb') as f:
        if f.read(8) != _MAGIC:
            raise NotClean('bad magic')
        while True:
            head = f.read(9)
            if len(head) < 9:
                raise NotClean('no DataEnd record')
            op, length = _HEAD.unpack(head)
            if op == _OP_CHUNK:
                body = f.read(length)
                if len(body) < length:
                    raise NotClean('cut chunk')
                try:
                    _chunk_messages(body, wanted, out)
                except NotClean:
                    raise
                except Exception as exc:  # noqa: BLE001 - any damage: the reader's way
                    raise NotClean(f'chunk: {exc}') from exc
            elif op == _OP_MESSAGE:
                body = f.read(length)
                if len(body) < length or length < _MSG_DATA:
                    raise NotClean('cut message')
                topic = wanted.get(_MSG_CHANNEL.unpack_from(body, 0)[0])
                if topic is not None:
                    out.append((topic, _MSG_LOG_TIME.unpack_from(body, 6)[0],
                                body[_MSG_DATA:]))
            elif op == _OP_DATA_END:
                return out
            else:
                f.seek(length, 1)


def messages(bag: Bag, topics: Iterable[str]) -> Iterator[Raw]:
    """Yield (topic, log time ns, CDR bytes) of the topics' messages in recording order.

    The fast walk (:func:`raw_messages`) when the bag is clean, else the bag reader.
    """
    topics = list(topics)
    try:
        yield from raw_messages(bag, topics)
    except NotClean:
        for raw in bag.messages(topics):
            yield raw.topic, raw.log_time, raw.data


# --- fields -----------------------------------------------------------------------------

_NS = 1_000_000_000
_STAMP = struct.Struct('<iI')           # builtin_interfaces/Time at the body start
_U32 = struct.Struct('<I')
_POSE = struct.Struct('<7d')            # position, orientation
_TWIST_AT = (7 + 36) * 8                # twist after pose + its covariance
_TWIST = struct.Struct('<6d')
_TORQUE_Y_AT = 4 * 8                    # force x, y, z, torque x, then torque y
_F64 = struct.Struct('<d')
_U32X2 = struct.Struct('<II')
_LE = b'\x00\x01'                       # CDR_LE encapsulation (XCDR1, little endian)
_BODY = 4                               # bytes of the encapsulation header
_doubles: dict[int, struct.Struct] = {}


def _string(data: bytes, pos: int) -> tuple[str, int]:
    """Read a CDR string at ``pos`` (4-aligned in the body); return it and the next pos."""
    pos += -(pos - _BODY) & 3
    (n,) = _U32.unpack_from(data, pos)
    pos += 4
    end = pos + n
    if end > len(data):
        raise ValueError('string runs past the message')
    return (data[pos:end - 1].decode() if n else ''), end


def _align8(pos: int) -> int:
    return pos + (-(pos - _BODY) & 7)


def _check(data: bytes) -> None:
    if data[:2] != _LE:
        raise ValueError('not little-endian CDR')


class _Odometry:
    """Odometry decoder; the layout after the frame ids is cached per frame-id bytes."""

    def __init__(self) -> None:
        self._ids = b''
        self._frames = ('', '')
        self._fixed: struct.Struct | None = None

    def __call__(self, data: bytes) -> tuple[int, str, str, tuple[float, ...]]:
        _check(data)
        fixed = self._fixed
        if fixed is not None and data[12:12 + len(self._ids)] == self._ids:
            v = fixed.unpack_from(data, _BODY)
            return v[0] * _NS + v[1], self._frames[0], self._frames[1], v[2:]
        sec, nsec = _STAMP.unpack_from(data, _BODY)
        frame, pos = _string(data, _BODY + 8)
        child, end = _string(data, pos)
        pos = _align8(end)
        values = _POSE.unpack_from(data, pos) + _TWIST.unpack_from(data, pos + _TWIST_AT)
        # stamp, the frame ids (and padding) skipped, pose, covariance skipped, twist
        self._ids = bytes(data[12:end])
        self._frames = (frame, child)
        self._fixed = struct.Struct(f'<iI{pos - _BODY - 8}x7d{_TWIST_AT - 56}x6d')
        return sec * _NS + nsec, frame, child, values


def _wrench(data: bytes) -> tuple[int, str, float]:
    _check(data)
    sec, nsec = _STAMP.unpack_from(data, _BODY)
    frame, pos = _string(data, _BODY + 8)
    return sec * _NS + nsec, frame, _F64.unpack_from(data, _align8(pos) + _TORQUE_Y_AT)[0]


def _float64(data: bytes) -> float:
    _check(data)
    return float(_F64.unpack_from(data, _BODY)[0])


def _float64_multi_array(data: bytes) -> tuple[tuple[str, ...], tuple[float, ...]]:
    _check(data)
    (ndim,) = _U32.unpack_from(data, _BODY)
    pos = _BODY + 4
    label = ''
    for k in range(ndim):
        text, pos = _string(data, pos)
        pos += (-(pos - _BODY) & 3) + 8  # size, stride (4-aligned)
        if k == 0:
            label = text
    pos += -(pos - _BODY) & 3
    pos += 4                             # data_offset
    (n,) = _U32.unpack_from(data, pos)
    pos += 4
    if n:
        pos = _align8(pos)
    fmt = _doubles.get(n)
    if fmt is None:
        fmt = _doubles[n] = struct.Struct(f'<{n}d')
    return (tuple(label.split(',')) if label else ()), fmt.unpack_from(data, pos)


def _generic(msgtype: str) -> Callable[[bytes], Any]:
    """Return the decoder of the same fields through rosbags' deserializer."""
    def odometry(data: bytes) -> tuple[int, str, str, tuple[float, ...]]:
        m = deserialize(data, msgtype)
        p, o = m.pose.pose.position, m.pose.pose.orientation
        lin, ang = m.twist.twist.linear, m.twist.twist.angular
        return (int(m.header.stamp.sec) * _NS + int(m.header.stamp.nanosec),
                m.header.frame_id, m.child_frame_id,
                (p.x, p.y, p.z, o.x, o.y, o.z, o.w, lin.x, lin.y, lin.z, ang.x, ang.y, ang.z))

    def wrench(data: bytes) -> tuple[int, str, float]:
        m = deserialize(data, msgtype)
        return (int(m.header.stamp.sec) * _NS + int(m.header.stamp.nanosec),
                m.header.frame_id, float(m.wrench.torque.y))

    def float64(data: bytes) -> float:
        return float(deserialize(data, msgtype).data)

    def multi_array(data: bytes) -> tuple[tuple[str, ...], tuple[float, ...]]:
        m = deserialize(data, msgtype)
        label = m.layout.dim[0].label if len(m.layout.dim) else ''
        return (tuple(label.split(',')) if label else ()), tuple(float(v) for v in m.data)

    return {ODOMETRY: odometry, WRENCH_STAMPED: wrench, FLOAT64: float64,
            FLOAT64_MULTI_ARRAY: multi_array}[msgtype]


#: RIHS01 hashes of the Jazzy definitions the direct decoders follow (tested against the
#: type store's, so they cannot drift; comparing against these needs no type store)
JAZZY_HASHES = {
    ODOMETRY: 'RIHS01_3cc97dc7fb7502f8714462c526d369e35b603cfc34d946e3f2eda2766dfec6e0',
    WRENCH_STAMPED: 'RIHS01_8dc3deaf06b2ab281f9f9a742a8961c328ca7cec16e3fd6586d3a5c83fa78f77',
    FLOAT64: 'RIHS01_705ba9c3d1a09df43737eb67095534de36fd426c0587779bda2bc51fe790182a',
    FLOAT64_MULTI_ARRAY:
        'RIHS01_1025ddc6b9552d191f89ef1a8d2f60f3d373e28b283d8891ddcc974e8c55397f',
}

#: the types decoded directly, and their decoder factories
FAST_TYPES: dict[str, Callable[[], Callable[[bytes], Any]]] = {
    ODOMETRY: _Odometry, WRENCH_STAMPED: lambda: _wrench, FLOAT64: lambda: _float64,
    FLOAT64_MULTI_ARRAY: lambda: _float64_multi_array}


def decoder(msgtype: str, type_hash: str = '', fast: bool = True) -> Callable[[bytes], Any]:
    """Return ``bytes -> fields`` for messages of ``msgtype`` (see the module doc).

    Args:
        msgtype: one of the four types above.
        type_hash: the bag's RIHS01 hash of the type ('' unknown): a different one (an
            other definition under the same name) is decoded by rosbags from the bag's
            own schema.
        fast: False: always rosbags (the reference the fast decoders are tested against).

    Raises:
        KeyError: another message type.
    """
    generic = _generic(msgtype)
    direct = FAST_TYPES[msgtype]()
    if not fast or (type_hash and type_hash != JAZZY_HASHES[msgtype]):
        return generic

    def decode(data: bytes) -> Any:
        try:
            return direct(data)
        except (struct.error, ValueError, UnicodeDecodeError):   # big-endian, malformed
            return generic(data)

    return decode
