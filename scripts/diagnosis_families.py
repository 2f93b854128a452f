"""Families of concealed-effect recordings from the independent generator, diagnosed with the full vocabulary.

    python scripts/diagnosis_families.py [--classes latency,offset,...] [--seeds 5] [--duration 40] [--workers 2]
        [--only FAMILY,...] [--json ROWS.json]

Each case is a ramp-and-chirp recording (RobStride 05 sampling at 500 Hz, 16-bit replies,
white velocity noise 0.02 rad/s unless the class is about the noise) made by
``sysid.experiment.independent`` with the effect(s) concealed, diagnosed by
``sysid.diagnosis.selection.diagnose`` with every candidate effect. A case passes when the
verdict and the findings are right and every parameter is within the tolerance below; pairs
also need the held-out NRMSE after both effects below the one after either alone. Prints one
line per case and a table per class (markdown, for docs/diagnosis.md).
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from concurrent.futures import ProcessPoolExecutor
from dataclasses import dataclass, field

import numpy as np

NOM = {"J": 5.2e-4, "Dc": 0.09, "Dv": 0.006}


@dataclass(frozen=True)
class Case:
    family: str
    seed: int
    truth: dict = field(default_factory=dict)
    expect: tuple[str, ...] = ()  # effects that must be found (verdict explained); () = no_missing_physics
    options: dict = field(default_factory=dict)  # independent_recording options (noise as a dict)
    opposing: bool = False


# |fitted - true| allowed per parameter: ("abs", x) or ("rel", x)
TOLERANCE = {
    "delay": ("abs", 0.003),
    "width": ("abs", 0.015),
    "Ds": ("rel", 0.20),
    "Dc_pos": ("rel", 0.10),
    "Dc_neg": ("rel", 0.10),
    "amplitude": ("rel", 0.25),
    "Dc_rate": ("rel", 0.25),
    "Kl": ("rel", 0.20),
}
EFFECT_KEYS = {
    "latency": ("delay",),
    "timing_offset": ("delay",),
    "deadzone": ("width",),
    "stribeck": ("Ds",),
    "coulomb_asymmetry": ("Dc_pos", "Dc_neg"),
    "cogging": ("amplitude",),
    "friction_drift": ("Dc_rate",),
    "load_dependent_friction": ("Kl",),
}
PAIRS = {
    "stribeck+latency": ({"Ds": 0.125, "ws": 0.6, "delay": 0.015}, ("stribeck", "latency"), False),
    "cogging+asymmetry": (
        {"amplitude": 0.015, "harmonic": 8, "phase": -1.0, "Dc_pos": 0.105, "Dc_neg": 0.085},
        ("cogging", "coulomb_asymmetry"),
        False,
    ),
    "deadband+drift": ({"width": 0.04, "Dc_rate": 0.0008}, ("deadzone", "friction_drift"), True),
    "latency+deadband": ({"delay": 0.02, "width": 0.04}, ("latency", "deadzone"), True),
    "asymmetry+latency": ({"Dc_pos": 0.1, "Dc_neg": 0.08, "delay": 0.02}, ("coulomb_asymmetry", "latency"), False),
    "cogging+latency": (
        {"amplitude": 0.015, "harmonic": 8, "phase": -1.0, "delay": 0.012},
        ("cogging", "latency"),
        False,
    ),
    "load+latency": ({"Kl": 0.25, "delay": 0.015}, ("load_dependent_friction", "latency"), True),
}


def cases(classes: list[str], seeds: int) -> list[Case]:
    out: list[Case] = []
    for family in classes:
        for i in range(seeds):
            seed = 1000 * (classes.index(family) + 1) + i
            if family == "latency":
                d = (0.010, 0.020, 0.030, 0.040, 0.050)[i % 5]
                out.append(Case(family, seed, {"delay": d}, ("latency",)))
            elif family == "offset":
                out.append(Case(family, seed, {}, ("timing_offset",), {"sample_offset": 1}))
            elif family == "deadband":
                w = (0.030, 0.035, 0.040, 0.045, 0.050)[i % 5]
                out.append(Case(family, seed, {"width": w}, ("deadzone",), opposing=True))
            elif family == "coloured":
                spec = (
                    {"kind": "ar1", "phi": 0.2},
                    {"kind": "ar1", "phi": 0.5},
                    {"kind": "ar1", "phi": 0.8},
                    {"kind": "ma", "m": 4},
                    {"kind": "lowpass", "cutoff_hz": 60.0, "order": 2},
                )[i % 5]
                out.append(Case(family, seed, {}, (), {"noise": {"std": 0.02, **spec}}))
            elif family == "clean":
                out.append(Case(family, seed, {}, ()))
            elif family == "pairs":
                for j, (name, (truth, expect, opposing)) in enumerate(PAIRS.items()):
                    out.append(Case(f"pair {name}", seed + 100 * j, truth, expect, opposing=opposing))
            else:
                raise SystemExit(f"unknown class {family!r}")
    return out


def _within(name: str, fitted: float, true: float) -> bool:
    kind, tol = TOLERANCE[name]
    return abs(fitted - true) <= (tol if kind == "abs" else tol * abs(true))


def run_case(case: Case, duration: float) -> dict:
    from sysid.diagnosis.selection import diagnose
    from sysid.experiment.independent import NoiseSpec, independent_recording, ramp_chirp

    options = dict(case.options)
    if "noise" in options:
        options["noise"] = NoiseSpec(**options["noise"])
    tau = ramp_chirp(500.0, opposing=case.opposing, duration=duration, rng=np.random.default_rng(case.seed))
    rec = independent_recording({**NOM, **case.truth}, tau, seed=case.seed, **options)
    rec.meta = {"motor_model": "rs05"}
    t0 = time.perf_counter()
    r = diagnose([rec]).report
    elapsed = time.perf_counter() - t0
    found = [f["effect"] for f in r["findings"]]
    ok = r["verdict"] == ("explained" if case.expect else "no_missing_physics") and sorted(found) == sorted(case.expect)
    errors = {}
    truth = {**case.truth, **({"delay": -0.002} if case.options.get("sample_offset") == 1 else {})}
    for f in r["findings"]:
        for key in EFFECT_KEYS.get(f["effect"], ()):
            if key in truth:
                errors[key] = f["params"][key] - truth[key]
                ok &= _within(key, f["params"][key], truth[key])
    if len(case.expect) == 2 and ok:
        singles = {t["effect"]: t["heldout_nrmse"] for t in r["tested"] if "heldout_nrmse" in t}
        alone = [singles[e if e != "timing_offset" else "latency"] for e in case.expect]
        ok &= r["final_model"]["heldout_nrmse"] < min(alone)
    return {
        "family": case.family,
        "seed": case.seed,
        "truth": case.truth,
        "options": case.options,
        "verdict": r["verdict"],
        "found": found,
        "errors": errors,
        "noise": [r["noise_model"]["kind"], round(r["noise_qd"], 4)],
        "heldout_nrmse": [r["baseline"]["heldout_nrmse"], r["final_model"]["heldout_nrmse"]],
        "ok": bool(ok),
        "time_s": round(elapsed, 1),
    }


def main() -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--classes", default="latency,offset,deadband,coloured,clean,pairs")
    p.add_argument("--seeds", type=int, default=5)
    p.add_argument("--duration", type=float, default=40.0)
    p.add_argument("--workers", type=int, default=2)
    p.add_argument("--only", help="comma-separated case families to run (e.g. 'pair load+latency')")
    p.add_argument("--json", help="write the rows here")
    args = p.parse_args()
    todo = cases(args.classes.split(","), args.seeds)
    if args.only:
        todo = [c for c in todo if c.family in args.only.split(",")]
    rows = []
    with ProcessPoolExecutor(max_workers=args.workers) as pool:
        for row in pool.map(run_case, todo, [args.duration] * len(todo)):
            rows.append(row)
            print(json.dumps(row, default=float), flush=True)
    print("\n| class | cases | right | worst parameter error | median time [s] |\n|---|---|---|---|---|")
    for family in dict.fromkeys(r["family"] for r in rows):
        sub = [r for r in rows if r["family"] == family]
        worst = {}
        for r in sub:
            for k, e in r["errors"].items():
                worst[k] = max(worst.get(k, 0.0), abs(e))
        text = ", ".join(f"{k} {v:.4g}" for k, v in worst.items()) or "-"
        med = float(np.median([r["time_s"] for r in sub]))
        print(f"| {family} | {len(sub)} | {sum(r['ok'] for r in sub)} | {text} | {med:.1f} |")
    if args.json:
        with open(args.json, "w") as fh:
            json.dump(rows, fh, indent=1, default=float)
    return 0 if all(r["ok"] for r in rows) else 1


if __name__ == "__main__":
    sys.exit(main())
