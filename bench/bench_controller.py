"""Benchmark: microseconds per controller step, and closed-loop simulated s per wall s.

Prints figures (no assertions); targets: <= 30 us per ``robust`` step with the full
68-entry basis. Run: ``python bench/bench_controller.py``.
"""
from __future__ import annotations

import time

import numpy as np

from auv_dive_control.basis import Basis, phi_reference
from auv_dive_control.laws import make_controller
from auv_dive_control.reference import SinusoidReference
from auv_dive_sim.scenario import (ScenarioConfig, make_plant, measurement_to_state,
                                   run_scenario)


def _states(n: int) -> list:
    """Realistic inputs: measurements along a short closed-loop REMUS run."""
    cfg = ScenarioConfig(duration=n * 0.02)
    plant = make_plant(cfg)
    ctrl = make_controller({'law': 'robust'})
    ref = SinusoidReference()
    from auv_dive_sim.plant import ActuatorCommand
    out = []
    for _ in range(n):
        s = measurement_to_state(plant.measure())
        r = ref(s.t)
        out.append((s, r))
        plant.step(0.02, ActuatorCommand(pitch_torque=ctrl.step(s, r, 0.02)))
    return out


def bench_steps(states: list, repeats: int = 3) -> None:
    for law in ('robust', 'paper', 'backstepping', 'pid'):
        best = float('inf')
        for _ in range(repeats):
            c = make_controller({'law': law})
            t0 = time.perf_counter()
            for s, r in states:
                c.step(s, r, 0.02)
            best = min(best, (time.perf_counter() - t0) / len(states))
        print(f'step  {law:<13} {best * 1e6:7.1f} us/step  (best of {repeats} x '
              f'{len(states)} steps)')


def bench_basis(n: int = 20000) -> None:
    b = Basis()
    nu, nd = np.ones(6), np.zeros(6)
    t0 = time.perf_counter()
    for _ in range(n):
        b.evaluate(0.1, 0.2, nu, nd)
    t1 = time.perf_counter()
    for _ in range(n // 10):
        phi_reference(0.1, 0.2, nu, nd)
    t2 = time.perf_counter()
    print(f'basis preallocated      {(t1 - t0) / n * 1e6:7.2f} us/call')
    print(f'basis with np.kron      {(t2 - t1) / (n // 10) * 1e6:7.2f} us/call')


def bench_closed_loop(duration: float = 60.0) -> None:
    for model, mode in (('remus100', 'fins'), ('remus100', 'ideal'), ('diving3', 'ideal')):
        cfg = ScenarioConfig(model=model, duration=duration, actuator_mode=mode)
        t0 = time.perf_counter()
        run_scenario(make_controller({'law': 'robust'}), cfg)
        wall = time.perf_counter() - t0
        print(f'loop  {model:<9} {mode:<6} robust, physics {cfg.physics_dt} s, control '
              f'{cfg.control_rate_hz:g} Hz: {duration / wall:6.1f} simulated s per wall s')


def main() -> None:
    states = _states(3000)
    bench_steps(states)
    bench_basis()
    bench_closed_loop()


if __name__ == '__main__':
    main()
