"""Servo diagnosis on logs of the independent servo + pendulum generator (python scripts/servo_independent_families.py).

The logs come from :mod:`sysid.experiment.independent_servo` (its own integrator, firmware law and
stick rule; no code shared with the fit's simulation), written as BAM JSON files and read back by the
project's reader, then diagnosed by ``diagnose_servo`` held out by kp (the lowest). For each case (no
concealed effect, ``stribeck``, ``load_dependent_friction``, ``backdrive_asymmetry``) and seed the
servo's friction, motor and concealed effect's size are drawn from ranges. Prints one Markdown row per
run; ``--json`` keeps the rows.
"""

from __future__ import annotations

import argparse
import json
import tempfile
import time
from pathlib import Path

import numpy as np

from sysid.diagnosis.servo import diagnose_servo
from sysid.experiment.independent_servo import write_independent_servo_log
from sysid.recording.load import load_recordings

CASES = ("none", "stribeck", "load_dependent_friction", "backdrive_asymmetry")
SCREENED = ("stribeck", "load_dependent_friction", "backdrive_asymmetry", "coulomb_asymmetry", "latency", "deadzone")


def draw(case: str, rng: np.random.Generator) -> dict[str, float]:
    """The truth: kt [N m/A], R [ohm], J [kg m^2], Dc [N m], Dv [N m s/rad] and the concealed effect's keys."""
    truth = {
        "kt": rng.uniform(1.2, 1.8),
        "R": rng.uniform(1.8, 3.0),
        "J": rng.uniform(0.003, 0.006),
        "Dc": rng.uniform(0.04, 0.1),
        "Dv": rng.uniform(0.005, 0.03),
    }
    if case == "stribeck":
        truth.update(Ds=truth["Dc"] * rng.uniform(1.8, 2.5), ws=rng.uniform(0.2, 0.6))
    elif case == "load_dependent_friction":
        truth.update(Kl=rng.uniform(0.12, 0.25))
    elif case == "backdrive_asymmetry":
        truth.update(Db=truth["Dc"] * rng.uniform(0.8, 1.5))
    return truth


def run(case: str, seed: int, kps: list[float], trajectories: list[str], duration: float, effects: tuple) -> dict:
    """One family diagnosed: its truth, the verdict, what was named first, and the held-out MAE [mrad]."""
    truth = draw(case, np.random.default_rng(1000 + seed))
    with tempfile.TemporaryDirectory() as tmp:
        paths = [
            write_independent_servo_log(
                Path(tmp) / f"{tr}_kp{kp:g}.json",
                truth,
                kp=kp,
                trajectory=tr,
                duration=duration,
                firmware_hz=250.0,
                seed=seed * 10 + i,
            )
            for i, (kp, tr) in enumerate((kp, tr) for kp in kps for tr in trajectories)
        ]
        recs = [r for p in paths for r in load_recordings(p)]
    t0 = time.perf_counter()
    report = diagnose_servo(recs, effects=effects)
    named = report["findings"] or report["partial"]
    return {
        "case": case,
        "seed": seed,
        "truth": truth,
        "verdict": report["verdict"],
        "first": named[0]["effect"] if named else "",
        "first_params": named[0]["params"] if named else {},
        "baseline_mrad": report["baseline"]["heldout_mae_mrad"],
        "final_mrad": report["final_model"]["heldout_mae_mrad"],
        "floor_mrad": report["floor"]["mae_mrad"],
        "accepted": [c["effect"] for c in report["candidates"] if c["accepted"]],
        "time_s": time.perf_counter() - t0,
    }


def row(r: dict) -> str:
    """One Markdown row."""
    truth = {k: v for k, v in r["truth"].items() if k in ("Ds", "ws", "Kl", "Db")}
    concealed = ", ".join(f"{k}={v:.3g}" for k, v in truth.items()) or "-"
    found = ", ".join(f"{k}={v:.3g}" for k, v in r["first_params"].items()) or "-"
    return (
        f"| {r['case']} | {r['seed']} | {concealed} | {r['verdict']} | {r['first'] or '-'} | {found} | "
        f"{r['baseline_mrad']:.3f} | {r['final_mrad']:.3f} | {r['floor_mrad']:.3f} | {r['time_s']:.0f} |"
    )


def main(argv: list[str] | None = None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--cases", default=",".join(CASES), help=f"cases, ',' between ({', '.join(CASES)})")
    ap.add_argument("--seeds", type=int, default=3, help="seeds per case")
    ap.add_argument("--kp", default="8,32", help="firmware gains (mx64), ',' between")
    ap.add_argument("--trajectories", default="lift_and_drop,sin_sin")
    ap.add_argument("--duration", type=float, default=3.0, help="s per run")
    ap.add_argument("--effects", default=",".join(SCREENED), help="the candidates screened")
    ap.add_argument("--json", type=Path, help="write the rows here")
    args = ap.parse_args(argv)
    kps = [float(k) for k in args.kp.split(",")]
    trajectories = args.trajectories.split(",")
    effects = tuple(e for e in args.effects.split(",") if e)
    print(
        "| case | seed | concealed | verdict | named first | its values | baseline held-out MAE [mrad] | "
        "final [mrad] | floor [mrad] | time [s] |"
    )
    print("|---|---|---|---|---|---|---|---|---|---|")
    rows = []
    for case in args.cases.split(","):
        for seed in range(args.seeds):
            rows.append(run(case, seed, kps, trajectories, args.duration, effects))
            print(row(rows[-1]), flush=True)
            if args.json:
                args.json.write_text(json.dumps(rows, indent=1) + "\n")


if __name__ == "__main__":
    main()
