"""The pure controller runtime: step schedule, supervisor cases, episodes, lifecycle, health."""
from __future__ import annotations

import math
from typing import Any

import numpy as np
import pytest

from auv_dive_control import params as cparams
from auv_dive_control.errors import ParameterError
from auv_dive_control.health import ERROR, OK, WARN
from auv_dive_control.laws import make_controller
from auv_dive_control.reference import Reference, SinusoidReference
from auv_dive_control.reference import StageConfig
from auv_dive_control.runtime import RUNTIME_INTERNALS, ControllerRuntime, RuntimeConfig
from auv_dive_control.state import VehicleState
from auv_dive_control.supervisor import SupervisorConfig
from test.conftest import CONFIG

NS = 1_000_000_000
P = 20_000_000          # 50 Hz period, ns


class FakeLaw:
    """A law that records what it is asked (every facade method)."""

    internal_names = ('a', 'b')

    def __init__(self) -> None:
        self.params = cparams.validate({'law': 'pid'})
        self.calls: list[tuple[float, float, float, float]] = []   # (t, z, z_d, dt)
        self.frozen: list[bool] = []
        self.resets = 0
        self.restarts = 0
        self._frozen = False
        self.out = 1.0

    def step(self, state: VehicleState, ref: Reference, dt: float) -> float:
        self.calls.append((state.t, float(state.eta[2]), ref.z_d, dt))
        self.frozen.append(self._frozen)
        return self.out

    def internals(self) -> np.ndarray:
        return np.array([float(len(self.calls)), self.out])

    def reset(self) -> None:
        self.resets += 1

    def freeze(self, frozen: bool) -> None:
        self._frozen = frozen

    def get_state(self) -> dict:
        return {}

    def set_state(self, state: dict) -> None:
        pass

    def set_params(self, params: Any) -> None:
        self.params = params


def st(t: float, z: float = 10.0, theta: float = 0.02, q: float = 0.0, u: float = 1.54,
       phi: float = 0.0) -> VehicleState:
    return VehicleState(t, np.array([0.0, 0.0, z, phi, theta, 0.0]),
                        np.array([u, 0.0, 0.0, 0.0, q, 0.0]), -u * math.sin(theta))


def runtime(lockstep: bool = True, law: Any = None, **cfg: Any) -> ControllerRuntime:
    logs: list[tuple[str, str]] = []
    rt = ControllerRuntime(law or FakeLaw(), RuntimeConfig(lockstep=lockstep, **cfg),
                           log=lambda level, text: logs.append((level, text)))
    rt.logs = logs          # type: ignore[attr-defined]
    return rt


def send(rt: ControllerRuntime, k: int, rx: float | None = None, **kw: Any) -> Any:
    """State number k (t = k * 20 ms), received at t (or ``rx``)."""
    t = k * 0.02
    return rt.on_state(k * P, st(t, **kw), t if rx is None else rx)


def robust_law() -> Any:
    return make_controller(cparams.load_params_file(CONFIG / 'controller_robust.yaml'))


# the reference stage (envelope, governor) off: the runtime then adds nothing between the
# reference and the law (the stage has its own tests in test_reference.py)
NO_STAGE = StageConfig(envelope=False, governor=False)


# -- headless entry and the step schedule --------------------------------------------
def test_control_equals_the_bare_law_bit_for_bit() -> None:
    law, ref = robust_law(), SinusoidReference()
    rt = ControllerRuntime(robust_law(), RuntimeConfig(lockstep=True, stage=NO_STAGE))
    assert rt.internal_names[:6] == RUNTIME_INTERNALS == (
        't', 'z_d', 'z_d_dot', 'z_d_ddot', 'tau_cmd', 'safe')
    assert rt.internal_names[6:] == tuple(law.internal_names)
    for k in range(300):
        s = st(k * 0.02, z=10.0 + 0.5 * math.sin(0.1 * k), q=0.01 * math.cos(0.2 * k))
        expected = law.step(s, ref(s.t), 0.02)
        out = rt.control(s)
        assert out.tau == expected and not out.safe
        assert out.ref == ref(s.t)
        np.testing.assert_array_equal(out.internals[6:], law.internals())
        np.testing.assert_array_equal(out.internals[:6], [s.t, *ref(s.t), expected, 0.0])


def test_headless_closed_loop_equals_the_bare_law_loop() -> None:
    from auv_dive_sim.plant import ActuatorCommand
    from auv_dive_sim.scenario import load_scenario, make_plant, measurement_to_state
    cfg = load_scenario(CONFIG / 'scenario_paper.yaml').replace(duration=20.0)
    raw = cparams.load_params_file(CONFIG / 'controller_robust.yaml')
    law, ref, tc = make_controller(raw), cfg.reference(), cfg.control_period
    rt = ControllerRuntime.headless(raw, cfg.control_rate_hz, reference=cfg.reference(),
                                    config=RuntimeConfig(stage=NO_STAGE))
    plants = make_plant(cfg), make_plant(cfg)
    for _ in range(int(round(cfg.duration / tc))):
        s_bare = measurement_to_state(plants[0].measure())
        s_rt = measurement_to_state(plants[1].measure())
        tau = law.step(s_bare, ref(s_bare.t), tc)
        out = rt.control(s_rt)
        assert out.tau == tau and not out.safe
        for p, u in zip(plants, (tau, out.tau)):
            p.step(tc, ActuatorCommand(pitch_torque=u, speed=cfg.u0))
    assert rt.steps == 1000 and max(abs(v) for v in (out.tau, tau)) > 0.0


def test_free_running_steps_once_per_new_state_never_on_a_bare_tick() -> None:
    law = FakeLaw()
    rt = runtime(lockstep=False, law=law)
    assert rt.on_tick(0.0, 0) is not None and law.calls == []     # nothing to step yet
    assert send(rt, 1) is None                                       # stored, not stepped
    cmd = rt.on_tick(0.021, 21_000_000)
    assert cmd.stepped and cmd.stamp_ns == 21_000_000 and len(law.calls) == 1
    for j in range(5):                      # ticks without a new state: held, no re-step
        cmd = rt.on_tick(0.041 + 0.02 * j, 41_000_000 + j * P)
        assert not cmd.stepped and cmd.tau == 1.0 and cmd.internals is None
    assert len(law.calls) == 1
    send(rt, 2, rx=0.14)
    assert rt.on_tick(0.141, 141_000_000).stepped and len(law.calls) == 2
    assert law.calls[1][3] == pytest.approx(0.02)                   # dt = stamp difference


def test_free_running_coalesces_a_flood_latest_wins_and_reports_it() -> None:
    law = FakeLaw()
    rt = runtime(lockstep=False, law=law)
    n = 0
    for tick in range(60):                  # 1.2 s: 50 states per 20 ms tick (2.5 kHz)
        for _ in range(50):
            n += 1
            rt.on_state(n * 400_000, st(n * 4e-4), n * 4e-4)
        cmd = rt.on_tick(n * 4e-4, n * 400_000)
        assert cmd.stepped and law.calls[-1][0] == pytest.approx(n * 4e-4)
    assert len(law.calls) == 60 and rt.coalesced == 60 * 49
    assert all(c[3] == pytest.approx(0.02) for c in law.calls[1:])
    rep = rt.health(n * 4e-4)
    assert (rep.level, rep.reason) == (WARN, 'flood')
    assert float(rep.values['state_rate']) > 2000
    assert any('flood' in text for _, text in rt.logs)


def test_lockstep_answers_each_state_with_its_stamp_and_dt_from_stamps() -> None:
    law = FakeLaw()
    rt = runtime(law=law)
    for k in (0, 1, 2, 4, 5):               # one state lost: dt 40 ms for that step
        cmd = send(rt, k)
        assert cmd.stepped and cmd.stamp_ns == k * P
    assert [c[3] for c in law.calls] == pytest.approx([0.02, 0.02, 0.02, 0.04, 0.02])
    assert rt.on_tick(1.0, NS) is None


# -- stamps ---------------------------------------------------------------------------
@pytest.mark.parametrize('lockstep', [True, False])
def test_negative_first_stamp_is_safe_then_good_states_recover(lockstep: bool) -> None:
    law = FakeLaw()
    rt = runtime(lockstep=lockstep, law=law)
    cmd = rt.on_state(-5 * NS, st(-5.0), 0.0)
    if lockstep:
        assert cmd.safe and cmd.tau == 0.0 and cmd.stamp_ns == -5 * NS
        assert cmd.internals[5] == 1.0                  # the safe column really set
    else:
        cmd = rt.on_tick(0.01, 10_000_000)
        assert cmd.safe and cmd.tau == 0.0
    assert law.calls == [] and law._frozen
    rep = rt.health(0.01)
    assert rep.level == ERROR and rep.message == 'safe state: negative stamp'
    send(rt, 1, rx=0.02)
    cmd = rt.on_tick(0.03, 30_000_000) if not lockstep else None
    assert len(law.calls) == 1 and not law.frozen[0]
    assert rt.health(0.03).level == OK and (cmd is None or cmd.stepped)


def test_zero_stamp_is_unset_only_when_the_clock_says_so() -> None:
    law = FakeLaw()
    rt = runtime(law=law)
    assert rt.on_state(0, st(0.0), 0.0, clock_ns=0).stepped     # a simulator at t = 0
    send(rt, 1)
    cmd = rt.on_state(0, st(0.0), 0.05, clock_ns=1_700_000_000 * NS)   # wall clock: unset
    assert cmd.safe and rt.health(0.05).message == 'safe state: zero (unset) stamp'
    assert len(law.calls) == 2 and law.resets == 0
    assert send(rt, 2).stepped


def test_repeated_stamp_holds_the_last_command() -> None:
    law = FakeLaw()
    rt = runtime(law=law)
    send(rt, 1)
    cmd = send(rt, 1)
    assert not cmd.safe and not cmd.stepped and cmd.tau == 1.0 and len(law.calls) == 1
    assert rt.health(0.03).reason == 'repeated'


def test_small_backwards_step_is_safe_large_one_is_a_restart() -> None:
    law = FakeLaw()
    rt = runtime(law=law, state_timeout=10.0)
    for k in range(100, 110):
        send(rt, k)
    assert send(rt, 105, rx=2.2).safe                     # 0.08 s back: rejected
    assert send(rt, 110, rx=2.21).stepped                # recovery
    assert law.resets == 0
    cmd = send(rt, 0, rx=2.3)                            # 2.2 s back: a new episode
    assert cmd.stepped and law.resets == 1 and rt.restarts == 1
    assert law.calls[-1][3] == 0.02                      # first step of an episode: period
    assert send(rt, 1, rx=2.32).stepped
    assert rt.health(2.33).reason == 'restarted'
    assert rt.health(2.33 + 2.1).reason == 'ok'          # the warning is held 2 s


def test_far_future_stamp_against_the_clock_is_rejected_once() -> None:
    law = FakeLaw()
    rt = runtime(law=law)
    clock = 5 * NS
    assert rt.on_state(5 * NS, st(5.0), 0.0, clock_ns=clock).stepped
    cmd = rt.on_state(10_000 * NS, st(10_000.0), 0.02, clock_ns=clock + P)
    assert cmd.safe and 'ahead of the clock' in rt.health(0.02).message
    # the far-future state did not become the reference: normal stamps go on at once
    assert rt.on_state(5 * NS + 2 * P, st(5.04), 0.04, clock_ns=clock + 2 * P).stepped
    # no clock yet (use_sim_time before /clock): no future check
    assert rt.on_state(5 * NS + 3 * P, st(5.06), 0.06, clock_ns=0).stepped


def test_stamp_jump_ahead_single_glitch_rejected_persistent_one_adopted() -> None:
    law = FakeLaw()
    rt = runtime(law=law)
    send(rt, 1)
    assert send(rt, 100_000, rx=0.04).safe               # 2000 s ahead, once
    assert send(rt, 2, rx=0.06).stepped                  # the episode goes on
    n_confirm = SupervisorConfig().confirm_states
    out = [send(rt, 100_000 + j, rx=0.08 + 0.02 * j) for j in range(n_confirm)]
    assert all(c.safe for c in out[:-1]) and out[-1].stepped   # the clock really jumped
    assert rt.restarts == 1 and law.resets == 1


# -- plausibility and jumps ------------------------------------------------------------
def _leaves(state: Any, prefix: str = '') -> dict[str, np.ndarray]:
    """Every field of a law's (nested NamedTuple) state, flattened to dotted names."""
    if hasattr(state, '_asdict'):
        out: dict[str, np.ndarray] = {}
        for key, value in state._asdict().items():
            out.update(_leaves(value, f'{prefix}{key}.'))
        return out
    return {prefix.rstrip('.'): np.asarray(state)}


@pytest.mark.parametrize('field,value', [('z', 1e300), ('z', -50.0), ('u', 1e300),
                                         ('q', 1e300), ('theta', 1.5), ('phi', -1.4)])
def test_implausible_state_never_enters_the_law(field: str, value: float) -> None:
    law = robust_law()
    rt = ControllerRuntime(law, RuntimeConfig(lockstep=True))
    for k in range(50):
        rt.control(st(k * 0.02))
    before = _leaves(law.get_state().state)
    out = rt.control(st(1.0, **{field: value}))
    assert out.safe and out.tau == 0.0 and out.internals[5] == 1.0
    after = _leaves(law.get_state().state)
    assert after.keys() == before.keys()
    for key, v in before.items():            # estimates and filters untouched
        np.testing.assert_array_equal(after[key], v, key)
    rep = rt.health(1.0)
    assert rep.message == 'safe state: implausible state'
    assert not rt.control(st(1.02)).safe


def test_twist_1e300_does_not_reset_the_estimates_on_every_message() -> None:
    clean, glitchy = robust_law(), robust_law()
    cfg = RuntimeConfig(lockstep=True, reference_amplitude=0.0)
    a = ControllerRuntime(clean, cfg)
    b = ControllerRuntime(glitchy, cfg)
    for k in range(500):
        s = st(k * 0.02, z=10.0 + 0.05 * math.sin(0.05 * k), theta=0.01 * math.cos(0.05 * k),
               q=-0.0005 * math.sin(0.05 * k))
        a.control(s)
        b.control(s)
        if k % 10 == 5:
            bad = s._replace(t=s.t + 0.01, nu=np.array([1e300, 0, 0, 0, 1e300, 0.0]))
            assert b.control(bad).safe
    # the glitches never reached the law: its estimates are those of the clean stream
    sa, sb = clean.get_state().state, glitchy.get_state().state
    assert np.linalg.norm(sa.W_hat) > 0 and sa.rho_hat != 8.33
    la, lb = _leaves(sa), _leaves(sb)
    assert la.keys() == lb.keys()
    for key, value in la.items():
        np.testing.assert_array_equal(lb[key], value, key)
    assert b.counts['implausible'] == 50 and 'law_fault' not in b.counts


def test_depth_glitch_rejected_and_a_confirmed_new_level_is_adopted() -> None:
    law = FakeLaw()
    rt = runtime(law=law)
    for k in range(10):
        send(rt, k)
    assert send(rt, 10, z=1000.0).safe                   # a 1000 m glitch (plausible depth)
    assert send(rt, 11).stepped
    assert all(c[1] == 10.0 for c in law.calls)          # it never reached the law
    n = SupervisorConfig().confirm_states
    out = [send(rt, 12 + j, z=15.0) for j in range(n)]   # nav filter corrected by 5 m
    assert all(c.safe for c in out[:-1]) and out[-1].stepped
    assert law.calls[-1][1] == 15.0 and law.resets == 0 and rt.restarts == 0


def test_unreadable_state_is_safe_and_named() -> None:
    rt = runtime()
    send(rt, 1)
    cmd = rt.on_state(2 * P, None, 0.04, error='odometry contains NaN or Inf')
    assert cmd.safe and cmd.stamp_ns == 2 * P
    rep = rt.health(0.04)
    assert rep.message == 'safe state: unreadable state' and 'NaN' in rep.values['fault']


def test_non_finite_law_output_resets_the_law_and_is_safe() -> None:
    law = FakeLaw()
    rt = runtime(law=law)
    send(rt, 1)
    law.out = math.nan
    cmd = send(rt, 2)
    assert cmd.safe and cmd.tau == 0.0 and law.resets == 1
    assert 'law output not finite' in rt.health(0.05).message
    law.out = 2.0
    assert send(rt, 3).tau == 2.0


# -- staleness ------------------------------------------------------------------------
def test_stale_stream_goes_safe_free_running_commands_zero_then_recovers() -> None:
    law = FakeLaw()
    rt = runtime(lockstep=False, law=law, state_timeout=0.3)
    send(rt, 1)
    for j in range(2, 17):                                # held while fresh (< 0.3 s)
        cmd = rt.on_tick(0.02 * j, j * P)
        assert cmd.tau == 1.0 and not cmd.safe and cmd.stepped == (j == 2)
    for j in range(17, 21):
        cmd = rt.on_tick(0.02 * j, j * P)
        assert cmd.safe and cmd.tau == 0.0 and cmd.internals[5] == 1.0
    assert rt.health(0.4).message.startswith('safe state: state stale')
    send(rt, 21, rx=0.41)
    cmd = rt.on_tick(0.42, 21 * P)
    assert cmd.stepped and rt.health(0.42).level == OK


# -- sources --------------------------------------------------------------------------
def test_second_publisher_is_ignored_and_reported_then_takes_over_when_alone() -> None:
    law = FakeLaw()
    rt = runtime(law=law)
    a, b = b'\x01' * 16, b'\x02' * 16
    for k in range(1, 20):
        assert rt.on_state(k * P, st(k * 0.02), k * 0.02, source_id=a).stepped
        assert rt.on_state(k * P + 1, st(k * 0.02, z=30.0), k * 0.02 + 1e-4,
                           source_id=b) is None
    assert all(c[1] == 10.0 for c in law.calls) and len(law.calls) == 19
    rep = rt.health(0.4)
    assert (rep.level, rep.reason) == (WARN, 'second_publisher')
    # a silent for longer than source_timeout (0.5 s): b is the source now, new episode
    cmd = rt.on_state(100 * P, st(2.0, z=30.0), 1.5, source_id=b)
    assert cmd.stepped and rt.restarts == 1 and law.resets == 1


def test_restart_in_topic_mode_restarts_the_prefilter_at_the_current_depth() -> None:
    rt = ControllerRuntime(robust_law(), RuntimeConfig(lockstep=True, reference_mode='topic',
                                                       prefilter_omega=0.5, stage=NO_STAGE))
    assert rt.on_reference(20.0, 0.0)
    for k in range(1, 200):
        rt.on_state(k * P, st(k * 0.02, z=10.0), k * 0.02)
    z_d_before = rt.control(st(4.0, z=10.0)).ref.z_d
    assert z_d_before > 11.0                              # on its way to 20 m
    out = rt.control(st(0.0, z=25.0))                    # the simulator restarted at 25 m
    assert rt.restarts == 1
    assert out.ref.z_d == pytest.approx(25.0, abs=1e-5) and out.ref.z_d_dot == pytest.approx(
        0.0, abs=1e-3)                                    # bumpless: from the current depth
    assert rt.control(st(0.02, z=25.0)).ref.z_d < 25.0   # toward the held set-point


# -- lifecycle ------------------------------------------------------------------------
def test_deactivate_neutral_once_inactive_silent_tracking_frozen_activate_bumpless() -> None:
    law = FakeLaw()
    rt = runtime(lockstep=False, law=law, reference_mode='topic')
    rt.on_reference(12.0, 0.0)
    for k in range(1, 50):
        send(rt, k)
        rt.on_tick(k * 0.02 + 0.001, k * P + 1_000_000)
    cmd = rt.deactivate(50 * P)
    assert cmd.tau == 0.0
    assert rt.health(1.0).reason == 'inactive'
    n = len(law.calls)
    for k in range(50, 60):               # the vehicle moves while disengaged
        send(rt, k, z=10.0 + 0.1 * (k - 49))
        assert rt.on_tick(k * 0.02 + 0.001, k * P) is None
    assert len(law.calls) == n + 10 and all(law.frozen[n:])   # tracking, adaptation frozen
    assert [c[2] for c in law.calls[n:]] == [c[1] for c in law.calls[n:]]   # z_d = z
    rt.activate()
    send(rt, 60, z=11.1)
    cmd = rt.on_tick(1.21, 60 * P + 1_000_000)
    assert cmd.stepped and not law.frozen[-1] and law.resets == 0
    assert law.calls[-1][2] == pytest.approx(11.1, abs=1e-3)   # from the current depth
    assert rt.health(1.21).level == OK


def test_runtime_created_inactive_commands_nothing_and_logs_no_deactivation() -> None:
    # A managed node after configure: inactive from the start, no "neutral command sent"
    # line (nothing was sent), tracking with kept estimates, engaged by activate().
    law = FakeLaw()
    logs: list[tuple[str, str]] = []
    rt = ControllerRuntime(law, RuntimeConfig(lockstep=True), active=False,
                           log=lambda level, text: logs.append((level, text)))
    assert not rt.active and rt.health(0.0).reason == 'inactive'
    assert send(rt, 1) is None and law.frozen == [True]
    assert logs == []
    rt.activate()
    cmd = send(rt, 2)
    assert cmd.stepped and law.frozen[-1] is False
    assert [text.split(':')[0] for _, text in logs] == ['activated']


def test_activate_with_reset_policy_resets_the_law() -> None:
    law = FakeLaw()
    rt = runtime(law=law, estimates_on_activate='reset')
    send(rt, 1)
    rt.deactivate(2 * P)
    assert send(rt, 2) is None and len(law.calls) == 1        # nothing steps while inactive
    rt.activate()
    assert law.resets == 1 and send(rt, 3).stepped


# -- live parameters ------------------------------------------------------------------
def test_switch_back_to_topic_restarts_the_prefilter_not_the_previous_episode() -> None:
    rt = ControllerRuntime(robust_law(), RuntimeConfig(lockstep=True, reference_mode='topic',
                                                       prefilter_omega=1.0, stage=NO_STAGE))
    rt.on_reference(20.0, 0.0)
    for k in range(1, 300):
        rt.control(st(k * 0.02, z=10.0))
    cfg = rt.config
    rt.configure(RuntimeConfig.from_values({'reference.mode': 'sinusoid'}, cfg))
    out = rt.control(st(6.0, z=10.0))
    assert out.ref == SinusoidReference()(6.0)
    rt.configure(RuntimeConfig.from_values({'reference.mode': 'topic'}, cfg))
    out = rt.control(st(6.02, z=11.0))
    assert out.ref.z_d == pytest.approx(11.0, abs=1e-4)        # current depth, not ~20 m


def test_prefilter_bandwidth_change_keeps_its_state_and_lockstep_is_read_only() -> None:
    rt = ControllerRuntime(robust_law(), RuntimeConfig(lockstep=True, reference_mode='topic'))
    rt.on_reference(15.0, 0.0)
    for k in range(1, 100):
        z_d = rt.control(st(k * 0.02)).ref.z_d
    rt.configure(RuntimeConfig.from_values({'reference.prefilter_omega': 0.3}, rt.config))
    assert abs(rt.control(st(2.0)).ref.z_d - z_d) < 1e-3
    with pytest.raises(ParameterError, match='lockstep is read-only'):
        rt.configure(RuntimeConfig.from_values({'lockstep': False}, rt.config))


def test_non_finite_setpoint_is_ignored_and_reported_throttled() -> None:
    rt = runtime(reference_mode='topic')
    send(rt, 1)
    for j in range(20):
        assert not rt.on_reference(math.nan, 0.02 + 0.001 * j)
    assert rt.reference.setpoint is None
    assert rt.health(0.05).reason == 'rejected_setpoint'
    assert sum('set-point' in text for _, text in rt.logs) == 1


def test_config_values_are_validated_and_named() -> None:
    with pytest.raises(ParameterError, match='rate_hz'):
        RuntimeConfig.from_values({'rate_hz': -1.0})
    with pytest.raises(ParameterError, match='reference.mode'):
        RuntimeConfig.from_values({'reference.mode': 'wave'})
    with pytest.raises(ParameterError, match='depth_min'):
        RuntimeConfig.from_values({'supervisor.depth_min': 50.0, 'supervisor.depth_max': 10.0})
    cfg = RuntimeConfig.from_values({'rate_hz': 20, 'torque_frame': 'x',
                                     'supervisor.confirm_states': 3})
    assert cfg.period == 0.05 and cfg.supervisor.confirm_states == 3
    assert RuntimeConfig.from_values(cfg.values()) == cfg


# -- health ---------------------------------------------------------------------------
def test_health_reasons_are_distinct_and_change_once_per_episode() -> None:
    rt = runtime(lockstep=False)
    assert rt.health(0.0)[:2] == (WARN, 'no_state')
    rt.set_clock_ok(False)
    assert rt.health(0.0)[:2] == (ERROR, 'no_clock')
    rt.set_clock_ok(True)
    send(rt, 1)
    rt.on_tick(0.021, 21_000_000)
    assert rt.health(0.03)[:2] == (OK, 'ok') and rt.poll_health(0.03)
    send(rt, 3, rx=0.05)
    send(rt, 15, rx=0.3)
    assert rt.health(0.5)[:2] != (ERROR, 'not_stepping')
    send(rt, 30, rx=0.6)                  # states for 0.55 s, no tick since 0.021 s
    assert rt.health(0.61)[:2] == (ERROR, 'not_stepping')
    assert rt.health(1.2)[:2] == (ERROR, 'safe')           # and stale later
    # A stall of the whole source (states and sim time stop 0.8 s, so no tick can come):
    # stale while it lasts, and the first state after it is no 'not stepping' error.
    rt = runtime(lockstep=False)
    for k in range(1, 51):
        send(rt, k)
        rt.on_tick(0.02 * k + 0.001, k * P + 1_000_000)
    rt.check(1.6)
    assert rt.health(1.6)[:2] == (ERROR, 'safe')
    send(rt, 51, rx=1.8)
    assert rt.health(1.81)[:2] == (OK, 'ok')
    rt.on_tick(1.82, 51 * P + 1_000_000)
    assert rt.health(1.83)[:2] == (OK, 'ok')
    rt = runtime(lockstep=False)
    send(rt, 1)
    rt.on_tick(0.021, 21_000_000)
    rt.poll_health(0.021)
    # 50 unreadable states: one change in, one out
    changes = 0
    for k in range(2, 52):
        rt.on_state(k * P, None, 0.02 * k + 0.001, error='NaN')
        changes += rt.poll_health(0.02 * k)
        rt.on_tick(0.02 * k + 0.002, k * P + 2_000_000)
        changes += rt.poll_health(0.02 * k + 0.002)
    assert changes == 1
    send(rt, 52, rx=1.04)
    rt.on_tick(1.041, 52 * P + 1_000_000)
    assert rt.poll_health(1.041)
    assert rt.health(1.041).level == ERROR        # the episode, reported once (latched)
    assert rt.health(1.041).level == OK
    assert rt.counts['unreadable'] == 50
    # a late tick: starvation
    rt.on_tick(1.2, 60 * P)
    assert rt.health(1.2).reason == 'timer_starvation'
    assert sum('safe state' in t for _, t in rt.logs) == 1     # logged once, not 50 times
