"""Record a lockstep closed-loop run offline (no DDS) into a bag with the nodes' topics.

Each control instant t_k: the plant's measurement goes out as ``odom`` (ENU/FLU, built
by ``auv_dive_interfaces.conversions.state_to_odometry``), the controller steps on the
state read back from that message (as the controller node does) and its command goes out
as ``cmd/pitch_torque`` stamped t_k, then ``controller/internals``, ``sim/truth`` and
``clock``. Log time = sim time. Used by tests and benchmarks for replay and reports, and
to make a bag of a headless run.
"""
from __future__ import annotations

import os
from pathlib import Path

from .writer import BagWriter, qos_dict, run_config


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
    from rclpy.serialization import serialize_message
    from rosgraph_msgs.msg import Clock

    from auv_dive_control import params as cparams
    from auv_dive_control.laws import make_controller
    from auv_dive_control.scenario import load_scenario, make_plant
    from auv_dive_control.state import VehicleState
    from auv_dive_interfaces import conversions as conv
    from auv_dive_sim.plant import ActuatorCommand

    cfg = load_scenario(scenario_file)
    if duration is not None:
        cfg = cfg.replace(duration=float(duration))
    raw = cparams.load_params_file(controller_params_file)
    names = {s.name for s in cparams.schema(raw.get('law', 'robust'))}
    controller = make_controller({k: v for k, v in raw.items() if k in names})
    plant = make_plant(cfg)
    ref_fn = cfg.reference()
    tc = cfg.control_period
    config = run_config({'controller_params': controller_params_file,
                         'scenario_file': scenario_file},
                        {'scenario': Path(scenario_file).stem, 'recorder_node': 'headless'})
    qos = [qos_dict()]
    n = int(round(cfg.duration / tc))
    with BagWriter(path, run_config=config) as w:
        c_clock = w.add_topic('/clock', 'rosgraph_msgs/msg/Clock', qos)
        c_odom = w.add_topic('/odom', 'nav_msgs/msg/Odometry', qos)
        c_cmd = w.add_topic('/cmd/pitch_torque', 'geometry_msgs/msg/WrenchStamped', qos)
        c_int = w.add_topic('/controller/internals', 'std_msgs/msg/Float64MultiArray',
                            [qos_dict(depth=100)])
        c_truth = w.add_topic('/sim/truth', 'std_msgs/msg/Float64MultiArray', qos)
        for _ in range(n):
            meas = plant.measure()
            t_ns = round(meas.t * 1e9)
            odom = conv.state_to_odometry(meas.t, meas.eta, meas.nu, meas.z_dot)
            w.write(c_clock, t_ns, serialize_message(Clock(clock=odom.header.stamp)))
            w.write(c_odom, t_ns, serialize_message(odom))
            f = conv.odometry_to_state_fields(odom)
            state = VehicleState(f.t, f.eta, f.nu, f.z_dot)
            tau = controller.step(state, ref_fn(f.t), tc)
            w.write(c_cmd, t_ns, serialize_message(
                conv.pitch_torque_to_wrench(tau, f.t, frame_id)))
            w.write(c_int, t_ns, serialize_message(
                conv.labelled_array(controller.internal_names, controller.internals())))
            truth = plant.truth()
            w.write(c_truth, t_ns, serialize_message(conv.labelled_array(
                ('t', 'f_q', 'b', 'b_inv_f_q', 'dfz'),
                [meas.t] + [truth.get(k, float('nan'))
                            for k in ('f_q', 'b', 'b_inv_f_q', 'dfz')])))
            plant.step(tc, ActuatorCommand(pitch_torque=tau, speed=cfg.u0))
    return n
