"""
auv_dive_bringup: starting the dive closed loop as ROS processes (above the nodes).

Modules: ``dive`` (the one command: simulator, controller and recorder, run to the end,
summary), ``processes`` (start and stop nodes as child processes).
"""

__all__ = ['dive', 'processes']
