"""
auv_dive_interfaces: the ROS boundary shared by all auv_dive nodes.

Modules: ``topics`` (names, frame ids), ``qos`` (profiles), ``frames`` (NED/FRD <->
ENU/FLU, pure numpy, no rclpy), ``conversions`` (messages <-> core values),
``parameters`` (declare + validate ROS parameters from a schema), ``runtime`` (spin
pattern), ``processes`` and ``probe`` (multi-process runs, tests, benchmarks),
``bringup`` (the one command). Importing the package imports no submodule, so the pure
``frames`` can be used without rclpy.
"""

__all__ = ['bringup', 'conversions', 'frames', 'parameters', 'probe', 'processes', 'qos',
           'runtime', 'topics']
