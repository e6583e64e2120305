"""Record a lockstep closed-loop run offline (no DDS) into a bag with the nodes' topics.

Each control instant t_k: the plant's measurement goes out as ``odom`` (ENU/FLU, built
by ``auv_dive_ros.conversions.state_to_odometry``: velocity over ground), ``fins``
(achieved angles, ``effort[0]`` = achieved pitch moment) and ``sim/truth`` (labels
``t, f_q, b, b_inv_f_q, dfz, tau``) as the simulator node publishes them; the state read
back from the odom message goes through the controller runtime
(:meth:`auv_dive_control.runtime.ControllerRuntime.control`, the controller node's own
runtime with the node parameters bringup gives it) and its command goes out as
``cmd/pitch_torque`` stamped t_k, then ``controller/internals`` (the runtime's row:
``t, z_d, z_d_dot, z_d_ddot, tau_cmd, safe`` then the law's names), and ``clock``.
Log time = the period's sim time t_k (as lockstep bags of the real nodes).

The law is the one the given controller file names; the plant is the scenario's (the
paper scenario drives real stern planes, ``actuator_mode: fins``: there the ``paper``
law diverges by design, use ``controller_robust.yaml`` for a run that tracks). The
controller node's and simulator's parameter files (from ``auv_dive_ros.run_params``,
``/**``-keyed, as the bring-up plan writes them) are embedded too, so replay and report
read the bag exactly as a bringup bag. Used by tests and benchmarks, and to make a bag of
a headless run.

The per-period loop is the one closed loop, ``auv_dive_sim.closed_loop.run_closed_loop``
(plant -> state -> ``control(state)`` -> plant), with ``read_state`` as its ``to_state``
and an observer that writes the command and internals messages.
"""
from __future__ import annotations

import math
import os
import tempfile
from pathlib import Path
from typing import Any

import numpy as np
from rclpy.serialization import serialize_message
from rosgraph_msgs.msg import Clock

from auv_dive_control import params as cparams
from auv_dive_control.runtime import ControllerRuntime
from auv_dive_control.runtime_config import RuntimeConfig
from auv_dive_control.state import VehicleState
from auv_dive_ros import contract
from auv_dive_ros import conversions as conv
from auv_dive_ros.parameters import write_params_file
from auv_dive_ros.run_params import controller_node_parameters, sim_parameters
from auv_dive_sim.closed_loop import Period, run_closed_loop
from auv_dive_sim.scenario import load_scenario, make_plant

from .msgdefs import serialize, typestore
from .writer import BagWriter, qos_dict, run_config

PARAMS_KEY = '/**'


def record_headless(path: str | os.PathLike[str], controller_params_file: str | Path,
                    scenario_file: str | Path, duration: float | None = None,
                    frame_id: str = 'base_link') -> int:
    """Run the scenario in lockstep and write the bag; return the number of control steps.

    Args:
        path: bag directory to create.
        controller_params_file: ROS 2 params YAML of the controller (embedded).
        scenario_file: plain-YAML scenario (embedded).
        duration: override the scenario's duration, s.
        frame_id: frame of the pitch-torque command ('base_link' FLU or 'base_link_frd').
    """
    cfg = load_scenario(scenario_file)
    if duration is not None:
        cfg = cfg.replace(duration=float(duration))
    raw = cparams.load_params_file(controller_params_file)
    names = {s.name for s in cparams.schema(raw.get('law', 'robust'))}
    node_values = controller_node_parameters(cfg, lockstep=True)
    runtime = ControllerRuntime.from_params({k: v for k, v in raw.items() if k in names},
                                            RuntimeConfig.from_values(node_values))
    plant = make_plant(cfg)
    tc = cfg.control_period
    with tempfile.TemporaryDirectory() as tmp:
        # '/**'-keyed, as the bring-up plan writes them (they apply under any namespace)
        node_file = write_params_file(Path(tmp) / 'controller_node.yaml', PARAMS_KEY,
                                      node_values)
        sim_file = write_params_file(Path(tmp) / 'simulator.yaml', PARAMS_KEY,
                                     sim_parameters(cfg, lockstep=True))
        config = run_config({'controller_params': controller_params_file,
                             'controller_node_params': node_file,
                             'simulator_params': sim_file,
                             'scenario_file': scenario_file},
                            {'scenario': Path(scenario_file).stem,
                             'recorder_node': 'headless'})
    qos = [qos_dict()]
    labels = runtime.internal_names
    n = int(round(cfg.duration / tc))
    with BagWriter(path, run_config=config) as w:
        c_clock = w.add_topic('/clock', 'rosgraph_msgs/msg/Clock', qos)
        c_odom = w.add_topic('/odom', 'nav_msgs/msg/Odometry', qos)
        c_fins = w.add_topic('/fins', 'sensor_msgs/msg/JointState', qos)
        c_cmd = w.add_topic('/cmd/pitch_torque', 'geometry_msgs/msg/WrenchStamped', qos)
        c_int = w.add_topic('/controller/internals', 'std_msgs/msg/Float64MultiArray',
                            [qos_dict(depth=100)])
        c_truth = w.add_topic('/sim/truth', 'std_msgs/msg/Float64MultiArray', qos)

        def read_state(meas: Any) -> VehicleState:
            """Publish the period's state messages; return the state the node reads back."""
            t_ns = round(meas.t * 1e9)
            odom = conv.state_to_odometry(meas.t, meas.eta, meas.nu, meas.z_dot)
            w.write(c_odom, t_ns, serialize_message(odom))
            w.write(c_fins, t_ns, _fins_cdr(t_ns, meas.stern_plane, meas.rudder,
                                            meas.pitch_torque))
            w.write(c_clock, t_ns, serialize_message(Clock(clock=odom.header.stamp)))
            truth = plant.truth()
            w.write(c_truth, t_ns, serialize_message(conv.labelled_array(
                contract.SIM_TRUTH_LABELS,
                [meas.t] + [truth.get(k, float('nan'))
                            for k in ('f_q', 'b', 'b_inv_f_q', 'dfz', 'tau')])))
            f = conv.odometry_to_state_fields(odom)
            return VehicleState(f.t, f.eta, f.nu, f.z_dot)

        def observe(period: Period) -> None:
            state, out = period.state, period.output
            t_ns = round(state.t * 1e9)
            w.write(c_cmd, t_ns, serialize_message(
                conv.pitch_torque_to_wrench(out.tau, state.t, frame_id)))
            w.write(c_int, t_ns, serialize_message(
                conv.labelled_array(labels, out.internals.tolist())))

        # no stop on |e_z| (a bag of a diverging run is wanted too); truth: read_state's
        run_closed_loop(plant, runtime, n, tc, cfg.u0, math.inf, to_state=read_state,
                        truth=False, observer=observe)
    return n


def _fins_cdr(t_ns: int, stern_plane: float, rudder: float, moment: float) -> bytes:
    """CDR of the simulator's ``fins`` JointState (rclpy's serialize_message pads it)."""
    ts = typestore().types
    header = ts['std_msgs/msg/Header'](
        ts['builtin_interfaces/msg/Time'](t_ns // 1_000_000_000, t_ns % 1_000_000_000),
        contract.FRAME_BASE_LINK_FRD)
    msg = ts['sensor_msgs/msg/JointState'](
        header, [contract.JOINT_STERN_PLANE, contract.JOINT_RUDDER],
        np.array([stern_plane, rudder], dtype=np.float64), np.zeros(0, dtype=np.float64),
        np.array([moment, 0.0], dtype=np.float64))
    return serialize(msg, 'sensor_msgs/msg/JointState')
