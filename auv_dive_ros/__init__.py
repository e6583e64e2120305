"""
auv_dive_ros: the ROS edge shared by all auv_dive nodes (imports rclpy and messages).

Modules: ``contract`` (the declarative table of topics, types, QoS profiles, frame ids,
labels, node names), ``contract_doc`` (its markdown tables for doc/), ``conversions``
(messages <-> core values, REP 103/105 at the wire, NED/FRD inside), ``parameters``
(declare + validate ROS parameters from a schema; read, check and write params files),
``run_params`` (the node parameters of a scenario run), ``main_loop`` (the Jazzy
spin-and-shutdown pattern, clean stops).
"""

__all__ = ['contract', 'contract_doc', 'conversions', 'main_loop', 'parameters', 'run_params']
