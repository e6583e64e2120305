"""
Console entry points of the nodes, interruptible from their first instruction.

``ros2 launch`` and the terminal send SIGINT to a node that may still be importing rclpy
and numpy (a second or more on a loaded machine); with Python's default handler that is
a ``KeyboardInterrupt`` traceback and exit code -2, which ``ros2 launch`` reports as a
died process. These entry points install a SIGINT/SIGTERM handler before anything else
that only notes the signal, import the node module named in the contract
(``contract.NODES``, by name: ``importlib``), and exit 0 when a stop came before the
node's own main loop takes the signals over (``auv_dive_ros.main_loop.run_node``).

``setup.py`` maps the console scripts here; ``python -m auv_dive_bringup.entry_points
simulator --ros-args ...`` is the same for the ``dive`` command.
"""
from __future__ import annotations

import importlib
import signal
import sys
from types import FrameType

__all__ = ['run', 'simulator', 'controller', 'controller_lifecycle', 'recorder', 'player',
           'main']

# Executable -> (module, function) (contract.NODES holds the same table; this module
# imports nothing heavy before the handlers are in place, so it keeps its own copy and a
# test checks the two agree).
ENTRIES = {'simulator': ('auv_dive_sim.node', 'main'),
           'controller': ('auv_dive_control.node', 'main'),
           'controller_lifecycle': ('auv_dive_control.node', 'main_lifecycle'),
           'recorder': ('auv_dive_bag.recorder', 'main'),
           'player': ('auv_dive_bag.player', 'main')}
MODULES = {exe: module for exe, (module, _) in ENTRIES.items()}


_STOPS: list[int] = []


def _note(signum: int, frame: FrameType | None) -> None:
    # While importing: only note the stop. An exception raised inside the import machinery
    # can come out as another one (RuntimeError from __set_name__), so none is raised.
    _STOPS.append(signum)


def _interrupt(signum: int, frame: FrameType | None) -> None:
    raise KeyboardInterrupt


def run(executable: str) -> int:
    """Import and run the node ``executable``; 0 if stopped while it was starting."""
    for sig in (signal.SIGINT, signal.SIGTERM):
        signal.signal(sig, _note)
    module_name, function = ENTRIES[executable]
    entry = getattr(importlib.import_module(module_name), function)
    for sig in (signal.SIGINT, signal.SIGTERM):
        signal.signal(sig, _interrupt)      # until the node's main loop takes them over
    try:
        if _STOPS:
            return 0
        code = entry()
    except KeyboardInterrupt:
        return 0
    return int(code or 0)


def simulator() -> None:
    """``ros2 run auv_dive simulator``."""
    sys.exit(run('simulator'))


def controller() -> None:
    """``ros2 run auv_dive controller``."""
    sys.exit(run('controller'))


def controller_lifecycle() -> None:
    """``ros2 run auv_dive controller_lifecycle`` (the managed node)."""
    sys.exit(run('controller_lifecycle'))


def recorder() -> None:
    """``ros2 run auv_dive recorder``."""
    sys.exit(run('recorder'))


def player() -> None:
    """``ros2 run auv_dive player``."""
    sys.exit(run('player'))


def main(argv: list[str] | None = None) -> int:
    """``python -m auv_dive_bringup.entry_points EXECUTABLE [--ros-args ...]``."""
    args = sys.argv[1:] if argv is None else argv
    if not args or args[0] not in ENTRIES:
        print(f'usage: python -m auv_dive_bringup.entry_points {{{",".join(ENTRIES)}}} '
              '[--ros-args ...]', file=sys.stderr)
        return 2
    return run(args[0])


if __name__ == '__main__':
    sys.exit(main())
