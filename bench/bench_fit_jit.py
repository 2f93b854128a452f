"""Compiled (CasADi shell JIT) vs interpreted step functions of the output-error fit, in one process.

    python bench/bench_fit_jit.py [--effect lugre|stribeck|none] [--seconds 22.5] [--repeats 5]

Builds the same fit problem (a ramp recording at 500 Hz from the bench simulator with the effect
concealed, every parameter of the effect's model free) twice, once with the interpreter and once
with the step and sensitivity-step functions compiled to C (``sysid.fit.problem.jit_options``), and
prints the time of a simulation, of a simulation with sensitivities, and of a whole Ipopt solve from
the nominal start, with their ratios. Both must give the same numbers; the script checks that.
"""

from __future__ import annotations

import argparse
import os
import time

import numpy as np

import sysid.fit.problem as problem
from sysid.experiment.profiles import RampExperiment
from sysid.experiment.synthetic import synthetic_recording
from tribology import ComposedModel, LuGre, SensorSpec, Stribeck

NOM = {"J": 5.2e-4, "Dc": 0.09, "Dv": 0.006}
EFFECTS = {
    "lugre": (LuGre, {"sigma0": 4.0, "Fs": 0.12, "vs": 0.8}),
    "stribeck": (Stribeck, {"Ds": 0.125, "ws": 0.6}),
    "none": (None, {}),
}


def build(effect: str, seconds: float) -> tuple[problem.OutputErrorProblem, dict]:
    cls, extra = EFFECTS[effect]
    model = ComposedModel([cls()] if cls else [])
    truth = {k: v for k, v in {**NOM, **extra}.items() if k in model.parameter_names()}
    cycles = max(1, round(seconds / 11.25))
    rec = synthetic_recording(
        truth, RampExperiment(rate=0.08, peak=0.18, cycles=cycles), model=model, sensor=SensorSpec(qd_noise=0.03)
    )
    p = problem.OutputErrorProblem(model, [(rec, 0, rec.n)], list(model.parameter_names()), {})
    return p, model.nominal(**NOM)


def timed(fn, repeats: int) -> tuple[float, object]:
    out = fn()
    t0 = time.perf_counter()
    for _ in range(repeats):
        out = fn()
    return (time.perf_counter() - t0) / repeats, out


def run(effect: str, seconds: float, repeats: int, jit: bool) -> dict:
    problem._JIT = None if jit else {}  # None: probe the compiler; {}: the interpreter
    t0 = time.perf_counter()
    p, start = build(effect, seconds)
    p._build_nlp()
    build_s = time.perf_counter() - t0
    th = p.to_scaled(start)
    sim_s, sim = timed(lambda: np.asarray(p.sim_fn(th)).ravel(), repeats)
    sens_s, (r, J) = timed(lambda: p.res_jac(th), repeats)
    t1 = time.perf_counter()
    values, info = p.solve(start)
    solve_s = time.perf_counter() - t1
    return {
        "compiled": bool(problem._JIT),
        "samples": p.n,
        "build_s": build_s,
        "sim_s": sim_s,
        "sens_s": sens_s,
        "solve_s": solve_s,
        "iterations": info["iterations"],
        "sim": sim,
        "jac": np.asarray(J),
        "values": values,
    }


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--effect", default="lugre", choices=sorted(EFFECTS))
    ap.add_argument("--seconds", type=float, default=22.5)
    ap.add_argument("--repeats", type=int, default=5)
    args = ap.parse_args()
    print(f"load average at start: {os.getloadavg()[0]:.2f}")
    base = run(args.effect, args.seconds, args.repeats, jit=False)
    fast = run(args.effect, args.seconds, args.repeats, jit=True)
    if not fast["compiled"]:
        print("no working C compiler here: both runs used the interpreter")
    same = np.allclose(base["sim"], fast["sim"], rtol=1e-12, atol=1e-12) and np.allclose(
        base["jac"], fast["jac"], rtol=1e-9, atol=1e-12
    )
    print(f"{args.effect}: {base['samples']} samples; same simulation and sensitivities: {same}")
    print("| step functions | build [s] | simulation [ms] | with sensitivities [ms] | solve [s] (iterations) |")
    print("|---|---|---|---|---|")
    for name, r in (("interpreted", base), ("compiled", fast)):
        print(
            f"| {name} | {r['build_s']:.2f} | {1000 * r['sim_s']:.1f} | {1000 * r['sens_s']:.1f} | "
            f"{r['solve_s']:.2f} ({r['iterations']}) |"
        )
    print(
        f"ratios interpreted / compiled: simulation {base['sim_s'] / fast['sim_s']:.1f}x, sensitivities "
        f"{base['sens_s'] / fast['sens_s']:.1f}x, solve {base['solve_s'] / fast['solve_s']:.1f}x"
    )
    worst = max(abs(base["values"][k] / fast["values"][k] - 1.0) for k in base["values"])
    print(f"largest relative difference of the solved parameters: {worst:.2e}")


if __name__ == "__main__":
    main()
