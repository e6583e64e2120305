"""Launch the dive closed loop on a real ROS 2 Jazzy install (after colcon build).

    ros2 launch auv_dive dive.launch.py law:=robust lockstep:=true duration:=600.0

Equivalent of ``python -m auv_dive_bringup.dive`` (simulator, controller, recorder
as separate processes) for a sourced ROS workspace. It needs the ``launch`` and
``launch_ros`` packages, which the pip-only venv of this repository does not have, so it
cannot be run here; the tests only compile it. The bringup module also stops the nodes
at the end of the scenario and prints the summary; with ros2 launch, stop with Ctrl-C
and run ``ros2 run auv_dive bag report <bag>``.
"""
from __future__ import annotations

import os

from ament_index_python.packages import get_package_share_directory
from launch import LaunchDescription
from launch.actions import DeclareLaunchArgument
from launch.conditions import IfCondition
from launch.substitutions import LaunchConfiguration, PythonExpression
from launch_ros.actions import Node


def generate_launch_description() -> LaunchDescription:
    """Simulator + controller (+ recorder) with the paper's scenario parameters."""
    config = os.path.join(get_package_share_directory('auv_dive'), 'config')
    law = LaunchConfiguration('law')
    lockstep = LaunchConfiguration('lockstep')
    duration = LaunchConfiguration('duration')
    record = LaunchConfiguration('record')
    controller_file = PythonExpression(["'", config, "/controller_' + '", law, "' + '.yaml'"])
    return LaunchDescription([
        DeclareLaunchArgument('law', default_value='robust',
                              description='robust | paper | pid | backstepping'),
        DeclareLaunchArgument('lockstep', default_value='true',
                              description='deterministic lockstep (true) or real time'),
        DeclareLaunchArgument('duration', default_value='600.0',
                              description='simulated time, s (0.0 = run until stopped)'),
        DeclareLaunchArgument('record', default_value='true',
                              description='record the run with the auv_dive recorder'),
        DeclareLaunchArgument('bag', default_value='auv_dive_run',
                              description='bag directory to create'),
        Node(package='auv_dive', executable='recorder', name='auv_dive_recorder',
             condition=IfCondition(record),
             parameters=[os.path.join(config, 'recorder.yaml'),
                         {'output': LaunchConfiguration('bag')}]),
        Node(package='auv_dive', executable='controller', name='auv_dive_controller',
             parameters=[controller_file,
                         {'lockstep': lockstep, 'rate_hz': 50.0, 'use_sim_time': True,
                          'reference.mode': 'sinusoid', 'reference.mean': 10.0,
                          'reference.amplitude': 3.0, 'reference.omega': 0.2}]),
        Node(package='auv_dive', executable='simulator', name='auv_dive_simulator',
             parameters=[os.path.join(config, 'simulator.yaml'),
                         {'lockstep': lockstep, 'control_period': 0.02,
                          'duration': duration, 'actuator_mode': 'fins',
                          'wait_for_subscribers': ['odom:2']}]),
    ])
