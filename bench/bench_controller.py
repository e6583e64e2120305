"""Benchmark: microseconds per controller step, and closed-loop simulated s per wall s.

Prints figures (no assertions); targets: <= 25 us per ``robust`` step with the learning
extension (issue 11: planar regressor, composite learning every 0.1 s, fin model; the
issue-9 target was <= 20 us with the 68-entry basis), and >= 150 simulated s per wall s for
the closed loop (REMUS 100, fins, 50 Hz, through the controller runtime). Step times are
the best of a few repeats, in wall and in CPU time of this process (the CPU figure is less
disturbed by other jobs on a shared machine), and so are the closed-loop figures (after a
warm-up run: building the specialised law and model is a one-time cost, printed on its
own); the batch figure is one ``make_batch_controller`` step of n vehicles (the campaign
path).
Run: ``python bench/bench_controller.py``.
"""
from __future__ import annotations

import gc
import time

import numpy as np

from auv_dive_control.basis import Basis, phi_reference
from auv_dive_control.laws import (law_names, make_batch_controller, make_controller,
                                   update_params)
from auv_dive_control.reference import SinusoidReference
from auv_dive_sim.plant import ActuatorCommand
from auv_dive_sim.scenario import (ScenarioConfig, make_plant, measurement_to_state,
                                   run_scenario)


def _states(n: int) -> list:
    """Realistic inputs: measurements along a short closed-loop REMUS run."""
    cfg = ScenarioConfig(duration=n * 0.02)
    plant = make_plant(cfg)
    ctrl = make_controller({'law': 'robust'})
    ref = SinusoidReference()
    out = []
    for _ in range(n):
        s = measurement_to_state(plant.measure())
        r = ref(s.t)
        out.append((s, r))
        plant.step(0.02, ActuatorCommand(pitch_torque=ctrl.step(s, r, 0.02)))
    return out


def bench_steps(states: list, repeats: int = 5) -> None:
    for law in law_names():
        best = best_cpu = float('inf')
        for _ in range(repeats):
            c = make_controller({'law': law})
            t0, c0 = time.perf_counter(), time.process_time()
            for s, r in states:
                c.step(s, r, 0.02)
            best = min(best, (time.perf_counter() - t0) / len(states))
            best_cpu = min(best_cpu, (time.process_time() - c0) / len(states))
        print(f'step  {law:<13} {best * 1e6:7.1f} us/step wall, {best_cpu * 1e6:7.1f} us CPU '
              f'(best of {repeats} x {len(states)} steps)')


def bench_specialise(repeats: int = 20) -> None:
    """Cost of building a law (its step specialised) and of a live gain update."""
    t0 = time.perf_counter()
    c = make_controller({'law': 'robust'})
    first = time.perf_counter() - t0
    t0 = time.perf_counter()
    make_controller({'law': 'robust'})
    again = time.perf_counter() - t0
    best = float('inf')
    for i in range(repeats):
        t0 = time.perf_counter()
        update_params(c, {'k3': 10.0 + i})
        best = min(best, time.perf_counter() - t0)
    print(f'specialise robust: first build {first * 1e3:6.1f} ms, another {again * 1e3:5.2f} ms, '
          f'live gain update {best * 1e3:5.2f} ms (best of {repeats})')


def bench_batch(n: int = 64, steps: int = 500, repeats: int = 3) -> None:
    """One batch step of n vehicles (random-walk states), as the batched campaign does."""
    rng = np.random.default_rng(0)
    eta = np.zeros((steps, 6, n))
    nu = np.zeros((steps, 6, n))
    eta[:, 2] = 10.0 + 0.5 * rng.standard_normal((steps, n))
    eta[:, 4] = 0.1 * rng.standard_normal((steps, n))
    nu[:, 0] = 1.54
    nu[:, 4] = 0.05 * rng.standard_normal((steps, n))
    z_dot = 0.1 * rng.standard_normal((steps, n))
    ach = rng.standard_normal((steps, n))
    ref = SinusoidReference()
    refs = [ref(0.02 * k) for k in range(steps)]
    for law in law_names():
        best = float('inf')
        for _ in range(repeats):
            b = make_batch_controller({'law': law}, n)
            c0 = time.process_time()
            for k in range(steps):
                b.step(eta[k], nu[k], z_dot[k], refs[k], 0.02, ach[k])
                b.internals()
            best = min(best, (time.process_time() - c0) / steps)
        print(f'batch {law:<13} {best * 1e6:7.1f} us CPU per step of {n} vehicles '
              f'({best * 1e6 / n:5.2f} us per vehicle, with internals())')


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


def bench_closed_loop(duration: float = 60.0, repeats: int = 5) -> None:
    """
    Simulated s per wall s of the headless closed loop, best of ``repeats`` runs.

    A 2 s run first builds what the loop specialises (law, reference stage, model
    derivative: a one-time cost, printed by :func:`bench_specialise`); each timed run
    starts after a garbage collection.
    """
    for model, mode in (('remus100', 'fins'), ('remus100', 'ideal'), ('diving3', 'ideal')):
        run_scenario(make_controller({'law': 'robust'}),
                     ScenarioConfig(model=model, duration=2.0, actuator_mode=mode))
        cfg = ScenarioConfig(model=model, duration=duration, actuator_mode=mode)
        best = best_cpu = float('inf')
        for _ in range(repeats):
            gc.collect()
            t0, c0 = time.perf_counter(), time.process_time()
            run_scenario(make_controller({'law': 'robust'}), cfg)
            best = min(best, time.perf_counter() - t0)
            best_cpu = min(best_cpu, time.process_time() - c0)
        print(f'loop  {model:<9} {mode:<6} robust, physics {cfg.physics_dt} s, control '
              f'{cfg.control_rate_hz:g} Hz: {duration / best:6.1f} simulated s per wall s, '
              f'{duration / best_cpu:6.1f} per CPU s (best of {repeats} x {duration:g} s)')


def main() -> None:
    bench_specialise()
    bench_closed_loop()       # first: the step benchmarks' inputs would slow its collections
    states = _states(3000)
    bench_steps(states)
    bench_batch()
    bench_basis()


if __name__ == '__main__':
    main()
