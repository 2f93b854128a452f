"""Fit speed: CasADi/Ipopt output-error fit vs scipy.optimize.least_squares on the same 40 s, 500 Hz data.

    python bench/bench_fit.py [--repeats 3]

Both fit J, Dc, Dv of the same model (the shared tribology step) by free-run
velocity error from the same start; the baseline differentiates by finite
differences ('2-point'). Prints wall times, the ratio and the estimates.
"""

from __future__ import annotations

import argparse
import os
import time

import numpy as np
from scipy.optimize import least_squares

from sysid.experiment.profiles import RampExperiment
from sysid.experiment.synthetic import synthetic_recording
from sysid.fit.problem import OutputErrorProblem, equation_error_guess, fit_recordings
from tribology import MATH, CoulombViscous, SensorSpec

TRUTH = {"J": 6e-4, "Dc": 0.1, "Dv": 0.005}


def scipy_fit(rec, start):
    model = CoulombViscous()
    names = ("J", "Dc", "Dv")
    scale = np.array([model.parameter(n).scale for n in names])
    tau, y, h = rec.tau_cmd, rec.qd, np.diff(rec.t)

    def residual(theta):
        p = dict(zip(names, theta * scale))
        v, out = float(rec.qd[0]), np.empty(rec.n - 1)
        for k in range(rec.n - 1):
            v = model.step(p, v, 0.0, float(tau[k]), float(h[k]), xp=MATH)
            out[k] = v
        return out - y[1:]

    lo = [model.parameter(n).lower / s for n, s in zip(names, scale)]
    hi = [model.parameter(n).upper / s for n, s in zip(names, scale)]
    x0 = np.clip(np.array([start[n] for n in names]) / scale, lo, hi)
    sol = least_squares(residual, x0, bounds=(lo, hi), method="trf", x_scale="jac")
    return dict(zip(names, sol.x * scale)), sol.nfev


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--repeats", type=int, default=3)
    args = ap.parse_args()
    exp = RampExperiment(rate=0.1, peak=0.2, cycles=4, rest=0.95)
    rec = synthetic_recording(TRUTH, exp, sensor=SensorSpec(qd_noise=0.03), seed=1)
    print(f"recording: {rec.duration:.1f} s, {rec.n} samples at {1 / rec.dt:.0f} Hz; cpu count {os.cpu_count()}")
    start = equation_error_guess([rec], CoulombViscous())

    t_core, t_full = [], []
    for _ in range(args.repeats):
        t0 = time.perf_counter()
        prob = OutputErrorProblem(CoulombViscous(), [(rec, 0, rec.n)], ["J", "Dc", "Dv"], {})
        est, info = prob.solve(start)
        prob.covariance(est)
        t_core.append(time.perf_counter() - t0)
        t0 = time.perf_counter()
        fit_recordings([rec])
        t_full.append(time.perf_counter() - t0)
    t_sp = []
    for _ in range(args.repeats):
        t0 = time.perf_counter()
        est_sp, nfev = scipy_fit(rec, start)
        t_sp.append(time.perf_counter() - t0)
    core, full, sp = min(t_core), min(t_full), min(t_sp)
    print(f"casadi/ipopt fit (build + solve + covariance): {core:.3f} s  ({info['iterations']} iterations)")
    print(f"fit_recordings incl. hold-out refit and metrics: {full:.3f} s")
    print(f"scipy least_squares (trf, 2-point jac, {nfev} evaluations): {sp:.3f} s")
    print(f"ratio scipy / casadi: {sp / core:.1f}x")
    for n in ("J", "Dc", "Dv"):
        print(f"  {n}: casadi {est[n]:.6g}  scipy {est_sp[n]:.6g}  truth {TRUTH[n]:.6g}")


if __name__ == "__main__":
    main()
