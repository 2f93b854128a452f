"""The checkpoint selection rule (rl.policy.selection, printed by scripts/choose_checkpoint.py) on validation
tables written here."""

from __future__ import annotations

import json
from pathlib import Path

from rl.policy.selection import choose

ROOT = Path(__file__).resolve().parents[3]


def write_val(run: Path, step: str, level: int, success: float, mae: list[float] | None, model: Path) -> None:
    d = run / "val" / step
    d.mkdir(parents=True, exist_ok=True)
    cell = {"success_rate": success, "mae": mae}
    table = {"trials": 50, "seed": 1, "model": str(model), "cells": {f"velocity/{level}": cell}}
    (d / f"val_L{level}.json").write_text(json.dumps(table))


def test_default_rule_needs_every_trial_and_most_success_ranks_by_success_then_score(tmp_path: Path):
    model = tmp_path / "m.xml"
    model.write_text("<mujoco/>")
    run = tmp_path / "run"
    # imitation: 88 % with the lowest error; two PPO steps at 96 %, the second with a larger error
    for step, success, mae in (("ws", 88.0, [4.0, 3.9, 5.4]), ("100", 96.0, [7.5, 3.6, 4.0]),
                               ("200", 96.0, [9.7, 3.9, 4.0]), ("300", 94.0, [4.8, 3.6, 4.5])):  # fmt: skip
        write_val(run, step, 1, success, mae, model)
    rows, best = choose(run, "velocity", (1,))
    assert best is None and not any(r["ok"] for r in rows)
    rows, best = choose(run, "velocity", (1,), most_success=True)
    assert best == "100"
    assert {r["step"] for r in rows if r["ok"]} == {"100", "200"}
    # with every level the default asks for, steps validated on level 1 only are not candidates
    rows, best = choose(run, "velocity")
    assert best is None and all("not all validated" in r["why"] for r in rows)
    # a step with 100 % is the default rule's choice even when another has a lower error at 96 %
    write_val(run, "400", 1, 100.0, [8.0, 4.0, 4.0], model)
    assert choose(run, "velocity", (1,))[1] == "400"
    # success is summed over the levels; a level where every trial fell (no MAE) excludes the step, no crash
    for step, s3 in (("ws", 100.0), ("100", 90.0), ("200", 100.0), ("300", 100.0), ("400", 0.0)):
        write_val(run, step, 3, s3, None if s3 == 0.0 else [3.0, 3.0, 1.5], model)
    rows, best = choose(run, "velocity", (1, 3), most_success=True)
    assert best == "200"  # 96 + 100 beats 100 + 90 and 88 + 100; "400" (100 + 0) has no level-3 error
    assert next(r for r in rows if r["step"] == "400")["why"] == "a level with no successful trial"
    assert choose(run, "velocity", (1, 3))[1] is None


def test_bad_levels_and_a_missing_run_end_in_one_line_and_exit_2(tmp_path: Path):
    import subprocess
    import sys

    script = str(ROOT / "scripts" / "choose_checkpoint.py")
    (tmp_path / "run").mkdir()
    for argv, needle in (
        ([str(tmp_path / "run"), "velocity", "--levels", "one"], "--levels 'one'"),
        ([str(tmp_path / "nowhere"), "velocity"], "no such run directory"),
    ):
        r = subprocess.run([sys.executable, script, *argv], capture_output=True, text=True, timeout=120)
        assert r.returncode == 2
        assert r.stderr.strip().count("\n") == 0 and needle in r.stderr and "Traceback" not in r.stderr
