"""Checkpoint selection rule over the validation runs of scripts/validate.sh (seed 1).

    python scripts/choose_checkpoint.py RUN_DIR TASK [--levels 1,3,4] [--most-success]

Candidates: every RUN_DIR/val/<step>/ with val_L1.json, val_L3.json and val_L4.json, all validated
with the largest trial count found and the same seed and model, and 100 % success on each. Score,
lower is better: velocity, the sum over levels 1, 3 and 4 and vx, vy, wz of MAE / the paper's RL
MAE; station, the mean range [cm] over levels 1, 3 and 4. Prints every step and why it is or is not a candidate, and
the choice ("ws" is the imitation-only policy). scripts/ship.py applies the same rule.
``--levels`` validates on other levels; ``--most-success`` (for a model on which no step holds every
trial, e.g. one with a latency the teacher does not compensate) makes the steps with the highest
success, summed over the levels, the candidates instead of those with 100 % on each.
"""

from __future__ import annotations

import argparse
import hashlib
import json
import sys
from pathlib import Path

from rl.benchmark.evaluate import PAPER

LEVELS = (1, 3, 4)
LEVEL_NAMES = "levels 1, 3 and 4"


def choose(
    run: Path, task: str, levels: tuple[int, ...] = LEVELS, most_success: bool = False
) -> tuple[list[dict], str | None]:
    """(rows, chosen step); each row: step, trials, seed, model, ok, why, score, success (summed over levels)."""
    rows = []
    names = ", ".join(map(str, levels))
    for d in sorted(p for p in (run / "val").iterdir() if p.is_dir()) if (run / "val").is_dir() else []:
        files = [d / f"val_L{lv}.json" for lv in levels]
        if not all(f.exists() for f in files):
            rows.append({"step": d.name, "ok": False, "why": f"levels {names} not all validated"})
            continue
        tables = [json.loads(f.read_text()) for f in files]
        cells = [t["cells"].get(f"{task}/{lv}") for t, lv in zip(tables, levels)]
        if any(c is None for c in cells):
            rows.append({"step": d.name, "ok": False, "why": f"no {task} cells"})
            continue
        row = {
            "step": d.name,
            "trials": min(t["trials"] for t in tables),
            "seed": {t["seed"] for t in tables},
            "model": {
                hashlib.sha256(Path(t["model"]).read_bytes()).hexdigest() if Path(t["model"]).exists() else t["model"]
                for t in tables
            },
            "success": sum(c["success_rate"] for c in cells),
            "ok": most_success or all(c["success_rate"] == 100.0 for c in cells),
        }
        row["why"] = "" if row["ok"] else "not 100 % success"
        metric = [c.get("mae" if task == "velocity" else "range_cm") for c in cells]
        if any(m is None for m in metric):  # a level on which every trial fell has no error to score
            row["ok"], row["why"] = False, "a level with no successful trial"
        elif task == "velocity":
            row["score"] = sum(
                m / p for lv, mae in zip(levels, metric) for m, p in zip(mae, PAPER["rl"][lv]["velocity"][1])
            )
        else:
            row["score"] = sum(metric) / len(metric)
        rows.append(row)
    valid = [r for r in rows if "trials" in r]
    if valid:
        n = max(r["trials"] for r in valid)
        for r in valid:
            if r["trials"] < n:
                r["ok"], r["why"] = False, f"{r['trials']} trials, fewer than {n}"
            elif len(r["seed"]) > 1 or len(r["model"]) > 1 or r["seed"] != valid[0]["seed"]:
                r["ok"], r["why"] = False, "levels validated on different seeds or models"
    if most_success and any(r["ok"] for r in rows):
        top = max(r["success"] for r in rows if r["ok"])
        for r in rows:
            if r["ok"] and r["success"] < top:
                r["ok"], r["why"] = False, f"success {r['success']:.0f} below the highest {top:.0f}"
    best = min((r for r in rows if r["ok"]), key=lambda r: r["score"], default=None)
    return rows, (best["step"] if best else None)


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("run", metavar="RUN_DIR")
    ap.add_argument("task", choices=("velocity", "station"))
    ap.add_argument("--levels", default=",".join(map(str, LEVELS)), help="comma-separated validation levels")
    ap.add_argument("--most-success", action="store_true", help="candidates: the highest success, not 100 %%")
    args = ap.parse_args()
    try:
        levels = tuple(int(v) for v in args.levels.split(","))
    except ValueError:
        print(
            f"choose_checkpoint.py: --levels {args.levels!r} is not a comma-separated list of levels", file=sys.stderr
        )
        return 2
    if not Path(args.run).is_dir():
        print(f"choose_checkpoint.py: {args.run}: no such run directory", file=sys.stderr)
        return 2
    rows, best = choose(Path(args.run), args.task, levels, args.most_success)
    for r in rows:
        score = f"score {r['score']:.3f}, " if r.get("ok") and "score" in r else ""
        trials = f"{r['trials']} trials, " if "trials" in r else ""
        print(f"{r['step']:>8}: {score}{trials}{'candidate' if r['ok'] else 'excluded: ' + r['why']}")
    print("selected:", best or "none")
    return 0 if best else 1


if __name__ == "__main__":
    sys.exit(main())
