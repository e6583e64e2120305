"""Benchmark the REMUS 100 simulator core; prints real-time factors and per-call costs.

Single vehicle: 600 s at dt = 0.01 s with RK4 through ``Plant.step`` (fins mode, commands
held for 0.05 s as a 20 Hz controller would, plus one measure() per period). Batch:
``derivatives_batch`` + ``rk4_step`` for n vehicles, per-vehicle throughput, and the same
``Plant`` with a batch axis (``Plant.batch``: fins, noise, 50 Hz commands and measure()).
"""
from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from auv_dive_sim.integrators import rk4_step  # noqa: E402
from auv_dive_sim.plant import ActuatorCommand, Plant, SimConfig  # noqa: E402
from auv_dive_sim.remus100 import (Remus100Batch, derivatives, derivatives_batch,  # noqa: E402
                                   load_params, rhs_list, zero_input)


def bench_single(seconds: float, period: float) -> tuple[float, float]:
    """Return simulated seconds per wall second and per CPU second of this process."""
    plant = Plant(load_params(), SimConfig(actuator_mode='fins'))
    n = int(round(seconds / period))
    t0, c0 = time.perf_counter(), time.process_time()
    for k in range(n):
        plant.step(period, ActuatorCommand(pitch_torque=0.5 * np.sin(0.2 * k * period)))
        plant.measure()
    return seconds / (time.perf_counter() - t0), seconds / (time.process_time() - c0)


def bench_calls(n: int = 20000) -> tuple[float, float]:
    p = load_params()
    x = np.array([0.0, 0.0, 10.0, 0.05, 0.1, 0.2, 1.5, 0.02, 0.05, 0.1, -0.05, 0.08])
    u = zero_input(stern_plane=0.1, thrust=3.9, prop_torque=-0.543)
    xl, ul = x.tolist(), u.tolist()
    t0 = time.perf_counter()
    for _ in range(n):
        rhs_list(xl, ul, p)
    t_list = (time.perf_counter() - t0) / n
    t0 = time.perf_counter()
    for _ in range(n):
        derivatives(0.0, x, u, p)
    return t_list, (time.perf_counter() - t0) / n


def bench_batch(n_vehicles: int, seconds: float, dt: float) -> float:
    p = load_params()
    batch = Remus100Batch([p] * n_vehicles)
    x = np.tile(np.array([0.0, 0.0, 10.0, 0, 0, 0, 1.54, 0, 0, 0, 0, 0])[:, None],
                (1, n_vehicles))
    u = zero_input(thrust=3.84, prop_torque=-0.543)
    steps = int(round(seconds / dt))
    t0 = time.perf_counter()
    for _ in range(steps):
        x = rk4_step(derivatives_batch, 0.0, x, u, batch, dt)
    wall = time.perf_counter() - t0
    return seconds * n_vehicles / wall


def bench_batch_plant(n_vehicles: int, seconds: float) -> float:
    """Return vehicle-seconds per wall second of ``Plant.batch`` (fins, noise, 50 Hz)."""
    cfgs = [SimConfig(actuator_mode='fins', noise_enabled=True, noise_seed=i)
            for i in range(n_vehicles)]
    plant = Plant.batch([load_params()] * n_vehicles, cfgs)
    phase = np.arange(n_vehicles)
    steps = int(round(seconds / 0.02))
    t0 = time.perf_counter()
    for k in range(steps):
        plant.step(0.02, ActuatorCommand(pitch_torque=0.5 * np.sin(0.004 * k + phase)))
        plant.measure()
    return seconds * n_vehicles / (time.perf_counter() - t0)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument('--seconds', type=float, default=600.0, help='simulated time, s')
    ap.add_argument('--n', type=int, default=64, help='vehicles in the batch run')
    args = ap.parse_args()
    t_list, t_arr = bench_calls()
    print(f'derivative: {t_list * 1e6:.2f} us (float hot path), '
          f'{t_arr * 1e6:.2f} us (numpy in/out)')
    rtf, rtf_cpu = bench_single(args.seconds, 0.05)
    print(f'single vehicle, RK4 dt=0.01, {args.seconds:.0f} s (fins, 20 Hz commands and '
          f'measure): {rtf:.0f} simulated s per wall s (target >= 200; '
          f'{rtf_cpu:.0f} per CPU s)')
    rate = bench_batch(args.n, 60.0, 0.01)
    print(f'batch n={args.n}, RK4 dt=0.01: {rate:.0f} vehicle-seconds per wall s '
          f'({rate / args.n:.0f} x real time for each vehicle)')
    rate = bench_batch_plant(args.n, 60.0)
    print(f'batch Plant n={args.n} (fins, noise, 50 Hz step + measure): {rate:.0f} '
          f'vehicle-seconds per wall s')


if __name__ == '__main__':
    main()
