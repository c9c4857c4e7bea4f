"""Throughput of physics.simulate_batch against a per-trace loop written the obvious way.

    python scripts/bench_physics.py [--sizes 1 100 1000 10000 20000 50000] [--loop-traces 20]

All include the contact solve; 1024 output angles, 60 modes. simulate_batch is timed
for the default model (conforming contact, kinematic tread shear solved with the ring) and
for the paper's model (``physics.PAPER_EXACT``: fixed footprint, slip-only brush). The loop
evaluates the paper's model trace by trace and mode by mode (trapezoid integrals of Eq. 56's
alpha_n terms, Eq. 59's sum), and its traces are compared with the vectorised ones. The ratio
column is the default model's throughput over the paper model's, both from the same run.
"""

from __future__ import annotations

import argparse
import time

import numpy as np

from physics import PAPER_EXACT, TireParameters, simulate_batch
from physics.contact import brush_stress, project_on_ring, unitire_shape


def random_conditions(n, seed=0):
    rng = np.random.default_rng(seed)
    return dict(load_N=rng.uniform(2500, 6500, n), pressure_Pa=rng.uniform(1.8e5, 2.6e5, n),
                speed_mps=rng.uniform(3, 40, n), slip_ratio=rng.uniform(-0.1, 0.1, n),
                wear_m=rng.choice(np.arange(0, 6.5, 0.5), n) * 1e-3)


def loop_trace(p: TireParameters, Fz, P, V, kappa, wear, n_angles=1024, G=2048):
    """One trace the obvious way: Python loops over modes, full re-solve per fixed-point step."""
    l = p.l - wear
    R0 = p.R + p.h / 2 + l
    Om = V / R0
    A, I = p.b * p.h, p.b * p.h**3 / 12
    rhoA = p.rho * A

    def modal_amplitudes(a, vertical_only=False):
        h = 2 * np.pi / G
        phi = np.arange(-np.ceil(a / p.R / h) - 1, np.ceil(a / p.R / h) + 2) * h
        x = -p.R * phi
        q_z = Fz / (2 * a) * unitire_shape(x / a, p.unitire_n, p.unitire_lambda, p.unitire_skew)
        tau, _ = brush_stress(x, a, q_z, 0.0 if vertical_only else kappa, p.k_x, p.mu_s, p.mu_d)
        q_w, q_v, q_b = project_on_ring(phi, q_z, tau, l)
        C = []
        for n in range(p.n_modes + 1):
            s = (q_v + (1 - n * n) * q_b / p.R)
            re = np.trapezoid(s * np.cos(n * phi) + n * q_w * np.sin(n * phi), phi)
            im = np.trapezoid(-s * np.sin(n * phi) + n * q_w * np.cos(n * phi), phi)
            F = (re + 1j * im) / (np.pi if n else 2 * np.pi)
            n2 = n * n
            K = E_I * n2 * (n2 - 1) ** 2 / p.R**4 + P * p.b / p.R * n2 * (n2 - 1) + p.k_v + p.k_w * n2
            s0 = P * p.b * p.R + rhoA * p.R**2 * Om**2
            k = ((E_I * n2 / p.R**4 + s0 / p.R**2) * (n2 - 1) ** 2 + P * p.b / p.R * (n2 - 1)
                 + p.k_v + p.k_w * n2 - rhoA * Om**2 * (1 + n2))
            c = 0.0 if vertical_only else 2 * p.zeta * np.sqrt(rhoA * (1 + n2) * k)
            C.append(F / (K + 1j * n * Om * c))
        q0 = Fz / (2 * a) * unitire_shape(np.zeros(1), p.unitire_n, p.unitire_lambda, p.unitire_skew)[0]
        return np.array(C), q0

    E_I = p.E * I
    a = R0 * (p.q_ra2 * Fz / 2e5 / R0 + p.q_ra1 * np.sqrt(Fz / 2e5 / R0))
    for _ in range(60):
        C, q0 = modal_amplitudes(a, vertical_only=True)  # the contact rule: undamped, vertical load
        rho = sum((1j * n * C[n]).real for n in range(C.size)) + q0 * l / (p.b * p.E_tread)
        a_new = R0 * (p.q_ra2 * rho / R0 + p.q_ra1 * np.sqrt(rho / R0))
        if abs(a_new - a) < 1e-8:
            a = a_new
            break
        a = a_new
    C, _ = modal_amplitudes(a)
    phi_out = -np.pi + 2 * np.pi * np.arange(n_angles) / n_angles
    strain = np.zeros(n_angles)
    for n in range(C.size):
        strain += (-p.y / p.R**2) * (1j * (n - n**3) * C[n] * np.exp(1j * n * phi_out)).real
    return strain


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--sizes", type=int, nargs="+", default=[1, 100, 1000, 10000, 20000, 50000])
    ap.add_argument("--loop-traces", type=int, default=20)
    ap.add_argument("--repeats", type=int, default=3)
    args = ap.parse_args()
    p = TireParameters()
    for q in (p, PAPER_EXACT):
        simulate_batch(q, **random_conditions(2048, seed=99))  # warm caches

    from physics.threads import block_threads

    print(f"simulate_batch (1024 angles, 60 modes, contact solve included; blocks of 1024 traces on up to "
          f"{block_threads(None)} threads, as many as BLAS may use)")
    print("ratio = default / paper throughput from the same run (wall clock; 'cpu' from the "
          "process's CPU time, less sensitive to other jobs on a shared machine)")
    print(f"{'batch':>8} {'default [s]':>12} {'traces/s':>10} {'paper [s]':>10} {'traces/s':>10}"
          f" {'ratio':>7} {'cpu ratio':>9}")
    best_rate = 0.0
    for n in args.sizes:
        cond = random_conditions(n)
        best, cpu = [], []
        for q in (p, PAPER_EXACT):
            times, cpus = [], []
            for _ in range(args.repeats):
                t, c = time.perf_counter(), time.process_time()
                simulate_batch(q, **cond)
                times.append(time.perf_counter() - t)
                cpus.append(time.process_time() - c)
            best.append(min(times))
            cpu.append(min(cpus))
        best_rate = max(best_rate, n / best[1])
        print(f"{n:8d} {best[0]:12.4f} {n / best[0]:10.0f} {best[1]:10.4f} {n / best[1]:10.0f}"
              f" {best[1] / best[0]:7.3f} {cpu[1] / max(cpu[0], 1e-12):9.3f}")

    cond = random_conditions(args.loop_traces, seed=1)
    t = time.perf_counter()
    keys = ("load_N", "pressure_Pa", "speed_mps", "slip_ratio", "wear_m")
    loop = np.array([loop_trace(p, *(cond[k][i] for k in keys))
                     for i in range(args.loop_traces)])
    loop_rate = args.loop_traces / (time.perf_counter() - t)
    vec = simulate_batch(PAPER_EXACT, **cond).strain
    diff = np.abs(loop - vec).max() / np.abs(vec).max()
    print(f"\nper-trace loop: {loop_rate:.1f} traces/s ({args.loop_traces} traces); "
          f"max |loop - batch| / max|strain| = {diff:.1e}")
    print(f"speed-up of simulate_batch (paper's model) over the loop: {best_rate / loop_rate:.0f}x")


if __name__ == "__main__":
    main()
