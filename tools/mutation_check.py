"""
Mutation check of the law oracles: a hand-made fault in a law must make a test fail.

Each fault below is one textual change of a law source (e.g. the sign of the rho_hat
update). For each, in a scratch copy of the repository (the working tree, including
uncommitted files), the fault is applied alone and the law tests are run **without** the
scalar-vs-batch comparison (``test/auv_dive_control/laws/test_scalar_batch.py``): both
faces run the same step function, so a fault there cannot be caught by comparing them,
and the point is that independent oracles catch it. Prints a table fault -> failed tests
and exits 1 if any fault survives (2 if the unmutated tests fail).

    python tools/mutation_check.py               # every fault, about 20 s each
    python tools/mutation_check.py --only rho_sign pid_clamp --keep
"""
from __future__ import annotations

import argparse
import os
import shutil
import subprocess
import sys
import tempfile
import time
import xml.etree.ElementTree as ET
from dataclasses import dataclass
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
LAWS = 'auv_dive_control/laws'

# The law tests, minus the scalar-vs-batch comparison; slow (11 h) runs excluded.
TESTS = ('test/auv_dive_control/laws', 'test/auv_dive_control/test_depth_filter.py',
         'test/auv_dive_control/test_basis.py')
IGNORE = ('test/auv_dive_control/laws/test_scalar_batch.py',)


@dataclass(frozen=True)
class Fault:
    """One hand-made fault: replace ``old`` (exactly one occurrence) by ``new`` in ``path``."""

    name: str
    description: str
    path: str
    old: str
    new: str


FAULTS: tuple[Fault, ...] = (
    Fault('filter_damping', 'theta command filter damping 2 zeta w -> zeta w',
          f'{LAWS}/kinematics.py',
          '(w * w * (theta_d - k.th_c) - 2.0 * zeta * w',
          '(w * w * (theta_d - k.th_c) - zeta * w'),
    Fault('q_filter_damping', 'q command filter damping 2 zeta w -> zeta w',
          f'{LAWS}/kinematics.py',
          '(w * w * (q_d - k.q_c) - 2.0 * zeta * w', '(w * w * (q_d - k.q_c) - zeta * w'),
    Fault('w_driven_by_e_q', 'W tracking term driven by e_q instead of v_q',
          f'{LAWS}/adaptive.py', 'phi_s * (c.learn.tl * s.w_gamma * (v_q * track))',
          'phi_s * (c.learn.tl * s.w_gamma * (e_q * track))'),
    Fault('rho_sign', 'sign of the rho_hat update (euler)',
          f'{LAWS}/adaptive.py', 'r = rho - dt * s.rho_gamma * (v_q',
          'r = rho + dt * s.rho_gamma * (v_q'),
    Fault('rho_sign_exact', 'sign of the rho_hat update (exact)',
          f'{LAWS}/adaptive.py', '- gt * s.rho_gamma * v_q * q_c_dot',
          '+ gt * s.rho_gamma * v_q * q_c_dot'),
    Fault('projection_off', 'projection of L_hat switched off',
          f'{LAWS}/adaptive.py', '        if s.projection:\n            lm = s.l_max',
          '        if False:\n            lm = s.l_max'),
    Fault('xi_theta_sign', 'sign of the filter deficit in xi_theta',
          f'{LAWS}/kinematics.py', '(-s.k2 * xt + (o.q_c - o.q_d0) + xq)',
          '(-s.k2 * xt - (o.q_c - o.q_d0) + xq)'),
    Fault('v_theta_sign', 'compensated pitch error e_theta + xi_theta',
          f'{LAWS}/kinematics.py', 'e_th, e_th - k.xi_th,', 'e_th, e_th + k.xi_th,'),
    Fault('xi_z_sign', 'sign of the filter deficit in xi_z',
          f'{LAWS}/kinematics.py', '- u0 * (o.th_c - o.theta_d0)', '+ u0 * (o.th_c - o.theta_d0)'),
    Fault('xi_q_deficit_sign', 'sign of the torque deficit in xi_q',
          f'{LAWS}/kinematics.py', '(-s.k3 * xq + dtau)', '(-s.k3 * xq - dtau)'),
    Fault('leakage_sign', 'sign of the leakage of every L_hat and W_hat (erratum 3)',
          f'{LAWS}/adaptive.py', "    sg = s.sign  ", "    sg = -s.sign  "),
    Fault('leakage_sign_W', 'sign of the W_hat leakage Gamma2 (erratum 3)',
          f'{LAWS}/adaptive.py', 'else 1.0 + sg * gw * s.w_leak', 'else 1.0 - sg * gw * s.w_leak'),
    Fault('freeze_ignored', "saturation_adaptation 'freeze' ignored",
          f'{LAWS}/adaptive.py', "elif mode == 'freeze':", "elif mode == 'never':"),
    Fault('l4_l5_swapped', 'L4/L5 regressors swapped (erratum 4)',
          f'{LAWS}/adaptive.py',
          'l4 + dt * g4 * (v_q * q_c_dot * t2 + sg * a4 * (l4 - l40))\n'
          '            n5 = l5 + dt * g5 * (v_q * t3 + sg * a5 * (l5 - l50))',
          'l4 + dt * g4 * (v_q * t3 + sg * a4 * (l4 - l40))\n'
          '            n5 = l5 + dt * g5 * (v_q * q_c_dot * t2 + sg * a5 * (l5 - l50))'),
    Fault('rho_term_sign', 'sign of the rho_hat q_d\' gain term in the torque',
          f'{LAWS}/adaptive.py', 'tau = tau + rho * q_c_dot', 'tau = tau - rho * q_c_dot'),
    Fault('eta_ddot_gain', "eta'' filter gain dt/(tau + dt) -> tau/(tau + dt)",
          f'{LAWS}/adaptive.py', 'nu_dot *= dt / (ks.accel_tau + dt)',
          'nu_dot *= ks.accel_tau / (ks.accel_tau + dt)'),
    Fault('depth_filter_crossover', 'depth-filter crossover a = dt/(1 + w dt)',
          'auv_dive_control/depth_filter.py', 'a = omega * dt / (1.0 + omega * dt)',
          'a = dt / (1.0 + omega * dt)'),
    Fault('pid_clamp', 'PID depth integrator clamp int_z_max instead of int_z_max/ki_z',
          f'{LAWS}/pid.py', 'lim = s.int_z_max / ki_z', 'lim = s.int_z_max'),
    Fault('pid_hold', 'PID conditional integration never holds',
          f'{LAWS}/pid.py', 'e_z * (theta_raw - theta_d) > 0.0)',
          'e_z * (theta_raw - theta_d) > 1e9)'),
    Fault('pid_feedforward_sign', "PID feed-forward +z_d'/u",
          f'{LAWS}/pid.py', "ff: V | float = -inp.z_d_dot / u0",
          "ff: V | float = inp.z_d_dot / u0"),
    Fault('nominal_muw_sign', 'nominal model: sign of the Munk moment Muw u w',
          f'{LAWS}/nominal.py', '+ s.m_uw * u * w', '- s.m_uw * u * w'),
    Fault('nominal_rate_clip', "analytic theta_d' not zeroed at the pitch limit",
          f'{LAWS}/kinematics.py', '        if xp.any(clipped):\n', '        if False:\n'),
    # -- issue 11 branches ------------------------------------------------------------
    Fault('exact_filter_phi', 'exact second-order step: Phi[1,1] = E (1 + a), not E (1 - a)',
          'auv_dive_control/discrete.py', '-omega * omega * dt * e, e * (1.0 - a))',
          '-omega * omega * dt * e, e * (1.0 + a))'),
    Fault('ramp_invariant_slope', 'ramp-invariant step: the input ramp with the wrong sign',
          'auv_dive_control/discrete.py', 'e0 = x - u + v * dt', 'e0 = x - u - v * dt'),
    Fault('speed_tau_max', 'speed-scheduled torque limit ~ u instead of u^2',
          f'{LAWS}/kinematics.py', '(xp.minimum(margin * fin_limit * g_u, tau_max)',
          '(xp.minimum(margin * fin_limit * fin_coeff * u_new, tau_max)'),
    Fault('pid_speed_schedule', 'PID depth gains scaled by u/u_nominal instead of u_nominal/u',
          f'{LAWS}/pid.py', 'sz: V | float = s.u_nominal / u0 if',
          'sz: V | float = u0 / s.u_nominal if'),
    Fault('fin_knee', 'fin model: rate-limit knee rate * dt instead of rate * tc',
          'auv_dive_control/discrete.py', 'knee = rate * tc', 'knee = rate * dt'),
    Fault('fin_aware_hold_torque_only', "'both': tracking terms held only on the torque clip, "
          'not on the fin rate/angle limit', f'{LAWS}/adaptive.py',
          'track = xp.logical_not(limited)\n', 'track = xp.logical_not(clip_sat)\n'),
    Fault('composite_sign', 'composite-learning step uphill (theta + kappa grad)',
          f'{LAWS}/learning.py', 'theta = theta - grad\n', 'theta = theta + grad\n'),
    Fault('composite_no_forgetting', 'composite-learning memory without forgetting',
          f'{LAWS}/learning.py', 'mem += ls.memory * beta', 'mem += ls.memory'),
    Fault('composite_ridge_sign', 'ridge pushes away from the prior',
          f'{LAWS}/learning.py', 'grad += prior\n', 'grad -= prior\n'),
    Fault('confidence_inverted', 'confidence gate inverted (full use at a large error)',
          f'{LAWS}/adaptive.py', 'conf = xp.clip((s.r_hi - ratio) *',
          'conf = xp.clip((ratio - s.r_lo) *'),
    Fault('envelope_barrier', 'envelope barrier theta_up from z + z_min',
          f'{LAWS}/kinematics.py', 'up = xp.minimum(s.k_env * (z - inp.z_min) / u0, th)',
          'up = xp.minimum(s.k_env * (z + inp.z_min) / u0, th)'),
    Fault('envelope_rate_sign', "envelope bound's rate fed with the wrong sign",
          f'{LAWS}/kinematics.py', 'env_rate = xp.where(on_env, s.k_env * zr / u0, 0.0)',
          'env_rate = xp.where(on_env, -s.k_env * zr / u0, 0.0)'),
    Fault('l_hold_on_clip_off', 'L1, L2 not held while theta_d is clipped',
          f'{LAWS}/adaptive.py', 'if s.hold_on_clip and xp.any(o.clipped):',
          'if False and xp.any(o.clipped):'),
    Fault('bias_antiwindup_skipped', 'heave-bias anti-windup never holds (compensated on)',
          f'{LAWS}/adaptive.py', '* change\n' + ' ' * 32 + '< 0.0)',
          '* change\n' + ' ' * 32 + '< 1e9)'),
)


def _copy_tree(dest: Path) -> None:
    """Copy the working tree (tracked and untracked, not ignored) into ``dest``."""
    files = subprocess.run(['git', 'ls-files', '-co', '--exclude-standard', '-z'], cwd=REPO,
                           check=True, capture_output=True).stdout.decode().split('\0')
    for name in filter(None, files):
        src = REPO / name
        if src.is_file():
            target = dest / name
            target.parent.mkdir(parents=True, exist_ok=True)
            shutil.copy2(src, target)


def _run_tests(root: Path) -> tuple[int, list[str], float]:
    """Run the oracle tests in ``root``; return (exit code, failed test ids, wall s)."""
    report = root / 'mutation-junit.xml'
    cmd = [sys.executable, '-m', 'pytest', '-q', '-m', 'not slow',
           f'--junitxml={report}', *TESTS, *(f'--ignore={p}' for p in IGNORE)]
    env = dict(os.environ)
    env['PYTHONPATH'] = os.pathsep.join([str(root), str(root / 'test')]
                                        + [p for p in env.get('PYTHONPATH', '').split(
                                            os.pathsep) if p])
    t0 = time.monotonic()
    proc = subprocess.run(cmd, cwd=root, env=env, capture_output=True, text=True)
    wall = time.monotonic() - t0
    failed = []
    if report.is_file():
        for case in ET.parse(report).getroot().iter('testcase'):
            if case.find('failure') is not None or case.find('error') is not None:
                failed.append(f"{case.get('classname', '').rsplit('.', 1)[-1]}::"
                              f"{case.get('name')}")
        report.unlink()
    elif proc.returncode:
        failed.append(f'pytest exit {proc.returncode}: {proc.stdout[-300:]}{proc.stderr[-300:]}')
    return proc.returncode, failed, wall


def _apply(root: Path, fault: Fault) -> str:
    """Apply ``fault`` in ``root``; return the original text of the file."""
    path = root / fault.path
    text = path.read_text()
    count = text.count(fault.old)
    if count != 1:
        msg = f'fault {fault.name}: {fault.old!r} occurs {count} times in {fault.path}'
        raise SystemExit(msg)
    path.write_text(text.replace(fault.old, fault.new))
    return text


def main(argv: list[str] | None = None) -> int:
    """Run the check; returns the exit code."""
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[1])
    ap.add_argument('--only', nargs='*', default=None, help='fault names to run')
    ap.add_argument('--keep', action='store_true', help='keep the scratch copy')
    ap.add_argument('--list', action='store_true', help='list the faults and exit')
    args = ap.parse_args(argv)
    faults = [f for f in FAULTS if args.only is None or f.name in args.only]
    if args.list:
        for f in FAULTS:
            print(f'{f.name:<24} {f.path:<40} {f.description}')
        return 0
    unknown = set(args.only or ()) - {f.name for f in FAULTS}
    if unknown:
        print(f'error: unknown faults {sorted(unknown)}', file=sys.stderr)
        return 2
    scratch = Path(tempfile.mkdtemp(prefix='mutation-'))
    try:
        _copy_tree(scratch)
        for f in faults:                  # every fault applies to the unmutated sources
            _apply(scratch, f)
            shutil.copy2(REPO / f.path, scratch / f.path)
        code, failed, wall = _run_tests(scratch)
        if code != 0:
            print(f'error: the unmutated law tests fail: {failed}', file=sys.stderr)
            return 2
        print(f'baseline: the law tests pass without faults ({wall:.0f} s); tests: '
              f'{" ".join(TESTS)} minus {" ".join(IGNORE)}, -m "not slow"\n')
        rows = []
        for f in faults:
            original = _apply(scratch, f)
            try:
                code, failed, wall = _run_tests(scratch)
            finally:
                (scratch / f.path).write_text(original)
            rows.append((f, failed))
            status = f'caught by {len(failed)}' if failed else 'SURVIVED'
            print(f'{f.name:<24} {status} ({wall:.0f} s)', flush=True)
        print()
        print('| fault | file | caught by (tests that failed) |')
        print('|---|---|---|')
        for f, failed in rows:
            caught = ', '.join(failed) if failed else '**not caught**'
            print(f'| {f.name}: {f.description} | {f.path} | {caught} |')
        survived = [f.name for f, failed in rows if not failed]
        print(f'\n{len(rows) - len(survived)} of {len(rows)} faults caught'
              + (f'; survived: {survived}' if survived else ''))
        return 1 if survived else 0
    finally:
        if args.keep:
            print(f'scratch copy kept in {scratch}')
        else:
            shutil.rmtree(scratch, ignore_errors=True)


if __name__ == '__main__':
    sys.exit(main())
