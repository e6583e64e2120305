"""A stand-in for the ``launch`` and ``launch_ros`` packages (not in the venv).

Each class records its constructor arguments, so a test can build the launch
description of ``launch/dive.launch.py`` and compare it with the bring-up plan, and
call its event handlers with fake process-exit events. Only what dive.launch.py uses.
"""
from __future__ import annotations

import importlib.util
import sys
import types
from pathlib import Path
from typing import Any

import pytest

LAUNCH_FILE = Path(__file__).resolve().parents[1] / 'launch' / 'dive.launch.py'


class Recorded:
    """Base: keeps positional and keyword arguments."""

    def __init__(self, *args: Any, **kwargs: Any) -> None:
        self.args = args
        self.kwargs = kwargs

    def __repr__(self) -> str:
        return f'{type(self).__name__}({self.args}, {self.kwargs})'


class LaunchDescription(Recorded):
    @property
    def entities(self) -> list[Any]:
        return list(self.args[0])


class DeclareLaunchArgument(Recorded):
    @property
    def name(self) -> str:
        return self.args[0]


class OpaqueFunction(Recorded):
    def run(self, context: Any) -> Any:
        return self.kwargs['function'](context)


class RegisterEventHandler(Recorded):
    pass


class EmitEvent(Recorded):
    pass


class LogInfo(Recorded):
    pass


class TimerAction(Recorded):
    pass


class OnProcessExit(Recorded):
    pass


class Shutdown(Recorded):
    pass


class Node(Recorded):
    pass


class LaunchConfiguration(Recorded):
    def perform(self, context: Any) -> str:
        return context.launch_configurations[self.args[0]]


class Context:
    """A launch context with configurations (strings) and the shutdown flag."""

    def __init__(self, configurations: dict[str, str]) -> None:
        self.launch_configurations = dict(configurations)
        self.is_shutdown = False


class ExitEvent:
    def __init__(self, returncode: int) -> None:
        self.returncode = returncode


def _module(name: str, **attrs: Any) -> types.ModuleType:
    mod = types.ModuleType(name)
    for k, v in attrs.items():
        setattr(mod, k, v)
    return mod


def load_launch_file(monkeypatch: pytest.MonkeyPatch) -> types.ModuleType:
    """Import launch/dive.launch.py against the fake launch packages."""
    mods = {
        'launch': _module('launch', LaunchDescription=LaunchDescription),
        'launch.actions': _module('launch.actions', DeclareLaunchArgument=DeclareLaunchArgument,
                                  EmitEvent=EmitEvent, LogInfo=LogInfo,
                                  OpaqueFunction=OpaqueFunction,
                                  RegisterEventHandler=RegisterEventHandler,
                                  TimerAction=TimerAction),
        'launch.event_handlers': _module('launch.event_handlers', OnProcessExit=OnProcessExit),
        'launch.events': _module('launch.events', Shutdown=Shutdown),
        'launch.substitutions': _module('launch.substitutions',
                                        LaunchConfiguration=LaunchConfiguration),
        'launch_ros': _module('launch_ros'),
        'launch_ros.actions': _module('launch_ros.actions', Node=Node),
    }
    for name, mod in mods.items():
        monkeypatch.setitem(sys.modules, name, mod)
    spec = importlib.util.spec_from_file_location('dive_launch_under_test', LAUNCH_FILE)
    assert spec is not None and spec.loader is not None
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module
