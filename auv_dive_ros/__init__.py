"""
auv_dive_ros: the ROS edge shared by all auv_dive nodes (imports rclpy and messages).

Modules: ``contract`` (topic names, types, QoS profiles, frame ids, labels, node names),
``conversions`` (messages <-> core values, REP 103/105 at the wire, NED/FRD inside),
``parameters`` (declare + validate ROS parameters from a schema), ``main_loop`` (the
Jazzy spin-and-shutdown pattern).
"""

__all__ = ['contract', 'conversions', 'main_loop', 'parameters']
