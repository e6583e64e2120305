"""Launch the dive closed loop: the bring-up plan of ``auv_dive_bringup.plan``.

    ros2 launch auv_dive dive.launch.py law:=pid lockstep:=false duration:=60
    ros2 launch auv_dive dive.launch.py namespace:=/auv1 record:=false
    ros2 launch auv_dive dive.launch.py vehicles:=auv1,auv2 duration:=30

This file builds nothing of its own: it imports the plan from the installed package and
turns it into launch actions, so it starts what ``python -m auv_dive_bringup.dive``
starts (same processes, params files, waits, recorder inputs, timeouts). The arguments
are the plan's (``ros2 launch auv_dive dive.launch.py --show-args``), each checked:
``law`` is one of the registered laws, numbers are floats (``duration:=60`` is 60.0 s),
booleans true/false; a bad value is one error line and exit 1.

The run directory (``out:=``; default a new ``auv_dive_<YYYYmmdd_HHMMSS>``) holds
``params/`` and the bag ``bag/``. The launch ends when every simulator has finished
(exit 0 after ``duration``), after a short drain so the recorder closes the whole bag;
any node exiting otherwise, or the run not ending within its time limit, ends the launch
with exit code 1. Ctrl-C stops every node cleanly (bag closed, exit 0).
"""
from __future__ import annotations

import signal
from typing import Any

from launch import LaunchDescription
from launch.actions import (DeclareLaunchArgument, EmitEvent, LogInfo, OpaqueFunction,
                            RegisterEventHandler, TimerAction)
from launch.event_handlers import OnProcessExit
from launch.events import Shutdown
from launch.substitutions import LaunchConfiguration
from launch_ros.actions import Node

from auv_dive_bringup import plan as bringup_plan

PACKAGE = 'auv_dive'


class RunFailed(RuntimeError):
    """A node of the run exited otherwise than planned (launch exits 1 with this text)."""


def generate_launch_description() -> LaunchDescription:
    """The plan's arguments, then the plan itself (built once the arguments are known)."""
    args = [DeclareLaunchArgument(a.name, default_value=a.default, description=a.description,
                                  **({'choices': list(a.choices)} if a.choices else {}))
            for a in bringup_plan.ARGUMENTS]
    return LaunchDescription([*args, OpaqueFunction(function=launch_plan)])


def launch_plan(context: Any, *args: Any, **kwargs: Any) -> list[Any]:
    """Build the plan from the launch arguments and return its launch actions."""
    values = {a.name: LaunchConfiguration(a.name).perform(context)
              for a in bringup_plan.ARGUMENTS}
    plan = bringup_plan.plan_run(bringup_plan.options_from_arguments(values))
    return plan_actions(plan)


def plan_actions(plan: bringup_plan.Plan) -> list[Any]:
    """Launch actions of a plan: its nodes in order, the run's end, failures, time limit."""
    actions: list[Any] = [LogInfo(msg=plan.describe())]
    nodes = {}
    for p in plan.processes:
        nodes[p.label] = Node(package=PACKAGE, executable=p.executable, name=p.node,
                              namespace=p.namespace or None,
                              parameters=[str(f) for f in p.params_files], output='screen',
                              sigterm_timeout=str(plan.stop_timeout))
        actions.append(nodes[p.label])
    pending = {p.label for p in plan.processes if p.ends_run}

    def on_exit(label: str, ends_run: bool) -> Any:
        def handler(event: Any, context: Any) -> list[Any] | None:
            code = event.returncode
            if code == -signal.SIGINT and context.is_shutdown:
                # Ctrl-C landed before the node's interpreter ran any of its code (the
                # nodes take SIGINT over from their first instruction): it was still
                # starting, there was nothing to close.
                return [LogInfo(msg=f'{label} ended by the Ctrl-C SIGINT (exit -2) while '
                                'starting')]
            if code != 0:
                msg = f'{label} exited with code {code}; the run failed'
                raise RunFailed(msg)
            if context.is_shutdown:
                return None
            if not ends_run:
                msg = f'{label} exited before the end of the run'
                raise RunFailed(msg)
            pending.discard(label)
            if pending:
                return None
            return [LogInfo(msg=f'run finished; stopping in {plan.drain_time:g} s'),
                    TimerAction(period=plan.drain_time,
                                actions=[EmitEvent(event=Shutdown(reason='run finished'))])]
        return handler

    for p in plan.processes:
        actions.append(RegisterEventHandler(OnProcessExit(
            target_action=nodes[p.label], on_exit=on_exit(p.label, p.ends_run))))
    if plan.run_timeout is not None:
        def too_long(context: Any) -> None:
            msg = f'the run did not end within {plan.run_timeout:.0f} s wall'
            raise RunFailed(msg)
        actions.append(TimerAction(period=plan.run_timeout,
                                   actions=[OpaqueFunction(function=too_long)]))
    return actions
