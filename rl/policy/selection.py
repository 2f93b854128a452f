"""The checkpoint selection rule: which validated step of a training run is the one to ship.

A run's validations (scripts/validate.sh, seed 1) are RUN_DIR/VALIDATION_DIR/<step>/val_L<level>.json, one
benchmark table per level ("ws" is the imitation-only policy). Candidates: every step with a table for each
level, all validated with the largest trial count found and the same seed and model, and 100 % success on each
level. Score, lower is better: velocity, the sum over the levels and vx, vy, wz of MAE / the paper's RL MAE;
station, the mean range [cm] over the levels. With ``most_success`` (for a model on which no step holds every
trial, e.g. one with a latency the teacher does not compensate) the candidates are instead the steps with the
highest success, summed over the levels. scripts/choose_checkpoint.py prints the rule's rows; scripts/ship.py
and scripts/robot_transfer.py apply it.
"""

from __future__ import annotations

import hashlib
import json
from pathlib import Path

from rl.benchmark.evaluate import PAPER
from rl.policy.artefacts import VALIDATION_DIR

VALIDATION_LEVELS = (1, 3, 4)  # the benchmark levels a step is validated on unless told otherwise
VALIDATION_LEVEL_NAMES = "levels 1, 3 and 4"  # VALIDATION_LEVELS in words, for provenance text


def _model_id(path: str) -> str:
    """The SHA-256 of the model file a table was validated on, or its path when the file is gone."""
    return hashlib.sha256(Path(path).read_bytes()).hexdigest() if Path(path).exists() else path


def _score(task: str, levels: tuple[int, ...], metric: list) -> float:
    """Velocity: sum over levels and vx, vy, wz of MAE / the paper's RL MAE; station: the mean range [cm]."""
    if task == "velocity":
        return sum(m / p for lv, mae in zip(levels, metric) for m, p in zip(mae, PAPER["rl"][lv]["velocity"][1]))
    return sum(metric) / len(metric)


def _step_row(step_dir: Path, task: str, levels: tuple[int, ...], most_success: bool) -> dict:
    """One step's row: step, and when it has a table and a cell for each level: trials, seed, model, success
    (summed over levels), score; ok and why (empty when ok) in every row."""
    files = [step_dir / f"val_L{lv}.json" for lv in levels]
    if not all(f.exists() for f in files):
        return {"step": step_dir.name, "ok": False, "why": f"levels {', '.join(map(str, levels))} not all validated"}
    tables = [json.loads(f.read_text()) for f in files]
    cells = [t["cells"].get(f"{task}/{lv}") for t, lv in zip(tables, levels)]
    if any(c is None for c in cells):
        return {"step": step_dir.name, "ok": False, "why": f"no {task} cells"}
    row = {
        "step": step_dir.name,
        "trials": min(t["trials"] for t in tables),
        "seed": {t["seed"] for t in tables},
        "model": {_model_id(t["model"]) for t in tables},
        "success": sum(c["success_rate"] for c in cells),
        "ok": most_success or all(c["success_rate"] == 100.0 for c in cells),
    }
    row["why"] = "" if row["ok"] else "not 100 % success"
    metric = [c.get("mae" if task == "velocity" else "range_cm") for c in cells]
    if any(m is None for m in metric):  # a level on which every trial fell has no error to score
        row["ok"], row["why"] = False, "a level with no successful trial"
    else:
        row["score"] = _score(task, levels, metric)
    return row


def _exclude_unlike(rows: list[dict]) -> None:
    """Exclude the steps validated with fewer trials than the most, or on other seeds or models than the first."""
    valid = [r for r in rows if "trials" in r]
    if not valid:
        return
    n = max(r["trials"] for r in valid)
    for r in valid:
        if r["trials"] < n:
            r["ok"], r["why"] = False, f"{r['trials']} trials, fewer than {n}"
        elif len(r["seed"]) > 1 or len(r["model"]) > 1 or r["seed"] != valid[0]["seed"]:
            r["ok"], r["why"] = False, "levels validated on different seeds or models"


def _keep_most_success(rows: list[dict]) -> None:
    """Exclude the candidates whose success, summed over the levels, is below the highest."""
    if not any(r["ok"] for r in rows):
        return
    top = max(r["success"] for r in rows if r["ok"])
    for r in rows:
        if r["ok"] and r["success"] < top:
            r["ok"], r["why"] = False, f"success {r['success']:.0f} below the highest {top:.0f}"


def choose(
    run: Path, task: str, levels: tuple[int, ...] = VALIDATION_LEVELS, most_success: bool = False
) -> tuple[list[dict], str | None]:
    """(rows, chosen step) for the validations of ``run``; each row: step, trials, seed, model, ok, why, score,
    success (summed over levels); the chosen step is the candidate with the lowest score, None without one."""
    val = run / VALIDATION_DIR
    step_dirs = sorted(p for p in val.iterdir() if p.is_dir()) if val.is_dir() else []
    rows = [_step_row(d, task, levels, most_success) for d in step_dirs]
    _exclude_unlike(rows)
    if most_success:
        _keep_most_success(rows)
    best = min((r for r in rows if r["ok"]), key=lambda r: r["score"], default=None)
    return rows, (best["step"] if best else None)
