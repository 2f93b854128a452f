"""Servo diagnosis on families of emulated servo + pendulum logs (python scripts/servo_diagnosis_families.py).

For every case (no concealed effect, then each servo candidate: stribeck, load_dependent_friction,
backdrive_asymmetry, latency of 2-10 ms, deadzone, coulomb_asymmetry, lugre, cogging, friction_drift,
position_dependent_friction) and seed, the servo's
friction, motor, pendulum mass and the concealed effect's size are drawn from ranges (not the
tests' values), the BAM trajectories are run at each firmware kp
(sysid.experiment.servo.emulated_servo_log), and ``diagnose_servo`` (held out by kp, the lowest)
names what it finds. Prints one Markdown row per run and the hit rate per case; ``--json`` keeps
the rows.
"""

from __future__ import annotations

import argparse
import json
import math
import time
from pathlib import Path

import numpy as np

from sysid.diagnosis.servo import diagnose_servo
from sysid.experiment.servo import emulated_servo_log
from sysid.fit.servo import KNOT_MIN_SAMPLES, SERVO_EFFECTS, knot_samples
from tribology import PositionDependentFriction
from tribology.rig import BenchRig

CASES = ("none", *SERVO_EFFECTS)


def draw(case: str, rng: np.random.Generator) -> tuple[dict, dict, dict, float]:
    """(friction J [kg m^2], Dc [N m], Dv [N m s/rad]; motor kt [N m/A], R [ohm]; concealed effect; mass [kg])."""
    friction = {"J": rng.uniform(0.003, 0.006), "Dc": rng.uniform(0.04, 0.1), "Dv": rng.uniform(0.005, 0.03)}
    motor = {"kt": rng.uniform(1.2, 1.8), "R": rng.uniform(1.8, 3.0)}
    effects: dict = {}
    if case == "stribeck":
        effects = {"stribeck": {"Ds": friction["Dc"] * rng.uniform(1.8, 2.5), "ws": rng.uniform(0.2, 0.6)}}
    elif case == "load_dependent_friction":
        effects = {"load_dependent_friction": {"Kl": rng.uniform(0.12, 0.25)}}
    elif case == "backdrive_asymmetry":
        effects = {"backdrive_asymmetry": {"Db": friction["Dc"] * rng.uniform(0.8, 1.5)}}
    elif case == "latency":
        effects = {"latency": {"delay": rng.uniform(0.002, 0.010)}}
    elif case == "deadzone":
        effects = {"deadzone": {"width": rng.uniform(0.05, 0.15)}}
    elif case == "coulomb_asymmetry":
        ratio = rng.uniform(1.3, 1.8) ** rng.choice([-1.0, 1.0])
        effects = {"coulomb_asymmetry": {"Dc_pos": friction["Dc"] * ratio, "Dc_neg": friction["Dc"]}}
    elif case == "lugre":
        fs = friction["Dc"] * rng.uniform(1.8, 2.5)
        effects = {"lugre": {"sigma0": rng.uniform(30.0, 150.0), "Fs": fs, "vs": rng.uniform(0.2, 0.6)}}
    elif case == "cogging":
        amplitude = friction["Dc"] * rng.uniform(0.4, 0.8)
        harmonic = float(rng.integers(4, 25))
        effects = {"cogging": {"amplitude": amplitude, "harmonic": harmonic, "phase": rng.uniform(-math.pi, math.pi)}}
    elif case == "friction_drift":
        effects = {"friction_drift": {"Dc_rate": friction["Dc"] * rng.uniform(0.1, 0.2) * rng.choice([-1.0, 1.0])}}
    elif case == "position_dependent_friction":
        phase, cycles = rng.uniform(0.0, 2.0 * math.pi), rng.integers(1, 4)
        depth = friction["Dc"] * rng.uniform(0.4, 0.7)
        effects = {
            "position_dependent_friction": {
                f"dDc_{i}": depth * math.sin(2.0 * math.pi * cycles * i / 12 + phase) for i in range(12)
            }
        }
    return friction, motor, effects, rng.uniform(0.3, 0.8)


def param_errors(found: dict, truth: dict, recs: list) -> dict:
    """Relative error of each named parameter; a cogging phase's error in rad; a knot profile's as one figure.

    The profile error is the RMS of the fitted minus the true knot offsets over the knots the swing reaches
    (the fit holds one of them at 0: the difference is taken up to a constant), over the RMS of the true
    offsets' spread there."""
    if "dDc_0" in truth:
        reached = knot_samples(PositionDependentFriction(), recs) >= KNOT_MIN_SAMPLES
        keys = [f"dDc_{i}" for i in np.flatnonzero(reached)]
        diff = np.array([found[k] - truth[k] for k in keys])
        size = np.array([truth[k] for k in keys])
        return {"profile": float(np.std(diff) / max(float(np.std(size)), 1e-12))}
    out = {k: found[k] / v - 1.0 for k, v in truth.items() if k != "phase"}
    if "phase" in truth:
        out["phase_rad"] = float(math.remainder(found["phase"] - truth["phase"], 2.0 * math.pi))
    return out


def run_case(case: str, seed: int, args: argparse.Namespace) -> dict:
    rng = np.random.default_rng(1000 + seed)
    friction, motor, effects, mass = draw(case, rng)
    rig = BenchRig("pendulum", mass=mass, length=0.15)
    recs = [
        emulated_servo_log(
            "mx64",
            kp,
            tr,
            rig,
            friction=friction,
            motor=motor,
            effects=effects,
            seed=100 * seed + i,
            firmware_hz=args.firmware_hz,
            duration=args.duration,
        )[0]
        for i, (kp, tr) in enumerate((kp, tr) for kp in args.kps for tr in args.trajectories)
    ]
    t0 = time.perf_counter()
    r = diagnose_servo(recs)
    found = r["findings"] + r["partial"]
    first = found[0] if found else None
    truth = next(iter(effects.values()), {})
    errors = param_errors(first["params"], truth, recs) if first and first["effect"] in effects else {}
    named = first["effect"] if first else "-"
    return {
        "case": case,
        "seed": seed,
        "verdict": r["verdict"],
        "named": named,
        "correct": (case == "none" and r["verdict"] == "no_missing_physics" and not found)
        or (case != "none" and named == case),
        "param_error": errors,
        "baseline_mrad": r["baseline"]["heldout_mae_mrad"],
        "final_mrad": r["final_model"]["heldout_mae_mrad"],
        "floor_mrad": r["floor"]["mae_mrad"],
        "candidates": {c["effect"]: c["heldout_mae_mrad"] for c in r["candidates"]},
        "truth": {**friction, **motor, "mass": mass, **{k: v for e in effects.values() for k, v in e.items()}},
        "time_s": time.perf_counter() - t0,
    }


def main(argv: list[str] | None = None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--cases", default=",".join(CASES))
    ap.add_argument("--seeds", type=int, default=3, help="runs per case")
    ap.add_argument("--kps", default="8,32")
    ap.add_argument("--trajectories", default="lift_and_drop,up_and_down,sin_sin")
    ap.add_argument("--firmware-hz", type=float, default=500.0)
    ap.add_argument("--duration", type=float, default=4.0, help="seconds per run")
    ap.add_argument("--json", type=Path)
    args = ap.parse_args(argv)
    args.kps = [float(k) for k in args.kps.split(",")]
    args.trajectories = [t for t in args.trajectories.split(",") if t]
    rows = []
    print(
        "| case | seed | verdict | named first | parameter error | held-out MAE baseline -> final (floor) [mrad] | "
        f"{' / '.join(SERVO_EFFECTS)} [mrad] | time [s] |"
    )
    print("|---|---|---|---|---|---|---|---|")
    for case in args.cases.split(","):
        for seed in range(args.seeds):
            row = run_case(case, seed, args)
            rows.append(row)
            err = (
                ", ".join(
                    f"{k} {v:+.3f}" if k == "phase_rad" else f"{k} {100 * v:+.1f} %"
                    for k, v in row["param_error"].items()
                )
                or "-"
            )
            c = row["candidates"]
            cand = " / ".join(f"{c[n]:.3f}" if n in c else "-" for n in SERVO_EFFECTS)
            print(
                f"| {case} | {seed} | {row['verdict']} | {row['named']} | {err} | {row['baseline_mrad']:.3f} -> "
                f"{row['final_mrad']:.3f} ({row['floor_mrad']:.3f}) | {cand} | {row['time_s']:.1f} |",
                flush=True,
            )
    for case in dict.fromkeys(r["case"] for r in rows):
        sel = [r for r in rows if r["case"] == case]
        print(f"{case}: {sum(r['correct'] for r in sel)}/{len(sel)} correct")
    if args.json:
        args.json.write_text(json.dumps(rows, indent=2) + "\n")


if __name__ == "__main__":
    main()
