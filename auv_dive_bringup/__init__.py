"""
auv_dive_bringup: starting the dive closed loop as ROS processes (above the nodes).

Modules: ``plan`` (the one bring-up plan: processes, params files, waits, recorder
inputs, timeouts; ``launch/dive.launch.py`` and ``dive`` both run it), ``dive`` (the one
command: run the plan to the end, summary), ``processes`` (start and stop nodes as child
processes), ``entry_points`` (the nodes' console scripts, interruptible from the start).
"""

__all__ = ['dive', 'entry_points', 'plan', 'processes']
