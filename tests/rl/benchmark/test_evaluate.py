"""Benchmark runner and ballbot eval: process pool, outputs, policy refusal, demo hook."""

from __future__ import annotations

import json

import mujoco
import pytest

from ballbot.cli import main
from rl.benchmark.evaluate import PAPER, evaluate, lqr_factory, lqr_station_demo, markdown_table, write_outputs


def test_evaluate_process_pool_writes_table_and_plot(robot_xml, tmp_path):
    m = mujoco.MjModel.from_xml_path(str(robot_xml))
    table = evaluate(robot_xml, lqr_factory(m), ["velocity"], [1], trials=2, seed=3, workers=2, progress=False)
    serial = evaluate(robot_xml, lqr_factory(m), ["velocity"], [1], trials=2, seed=3, workers=1, progress=False)
    c, s = table["cells"]["velocity/1"], serial["cells"]["velocity/1"]
    assert c["trials"] == 2 and c["success_rate"] == 100.0
    assert c["mae"] == pytest.approx(s["mae"])  # deterministic whichever process runs a trial
    md = write_outputs(table, tmp_path / "t.json", tmp_path / "t.md", tmp_path / "t.png", paper_rows="lqr")
    assert "LQR (paper)" in md and "7.7 6.0 10.5" in md
    j = json.loads((tmp_path / "t.json").read_text())
    assert j["cells"]["velocity/1"]["mae"] == pytest.approx(c["mae"])
    assert (tmp_path / "t.png").stat().st_size > 10_000


def test_markdown_layout_has_both_tasks():
    table = {
        "controller": "lqr",
        "cells": {
            "velocity/1": {"level": 1, "success_rate": 100.0, "mae": [1.0, 2.0, 3.0], "std": [4.0, 5.0, 6.0]},
            "station/1": {"level": 1, "success_rate": 50.0, "range_cm": 8.25, "speed_cm_s": None},
        },
    }
    md = markdown_table(table)
    row = md.splitlines()[2]
    assert "| 100 | 1.0 2.0 3.0 | 4.0 5.0 6.0 | 50 | 8.2 | / |" in row
    assert PAPER["lqr"][1]["station"] == (100, 8.7, 3.1)


def test_cli_eval_station_json(robot_xml, tmp_path, capsys):
    out = tmp_path / "e.json"
    rc = main(
        [
            "eval",
            "--controller",
            "lqr",
            "--task",
            "station",
            "--level",
            "2",
            "--trials",
            "2",
            "--seed",
            "1",
            "--model",
            str(robot_xml),
            "--json",
            str(out),
            "--no-progress",
        ]
    )
    assert rc == 0
    j = json.loads(out.read_text())
    cell = j["cells"]["station/2"]
    assert cell["trials"] == 2 and len(cell["per_trial"]) == 2
    assert "Fixed P0 & random friction" in capsys.readouterr().out


def test_cli_eval_policy_path_needs_rl_envs(robot_xml, tmp_path, capsys):
    import importlib.util

    policy = tmp_path / "policy.zip"
    policy.write_bytes(b"not a policy")
    rc = main(
        [
            "eval",
            "--controller",
            str(policy),
            "--task",
            "velocity",
            "--level",
            "1",
            "--trials",
            "1",
            "--model",
            str(robot_xml),
        ]
    )
    err = capsys.readouterr().err.strip()
    if importlib.util.find_spec("stable_baselines3") is None:
        assert rc == 2 and err.splitlines() == [
            "ballbot eval: error: policy evaluation needs the RL extra: pip install -e '.[rl]'"
        ]
    else:  # the RL extra present: a bogus file must still be refused in one line
        assert rc == 2 and len(err.splitlines()) == 1 and "internal error" not in err


def test_cli_eval_bad_model_one_line(tmp_path, capsys):
    rc = main(["eval", "--controller", "lqr", "--task", "station", "--level", "1", "--model", str(tmp_path / "no.xml")])
    assert rc == 2 and len(capsys.readouterr().err.strip().splitlines()) == 1


def test_demo_hook(robot_xml):
    cell = lqr_station_demo(robot_xml, trials=1, seed=0)
    assert cell["trials_run"] == 1 and "success_rate" in cell and "markdown" in cell


def test_cli_eval_rest_reset_is_recorded(robot_xml, tmp_path, capsys):
    out = tmp_path / "r.json"
    rc = main(
        [
            "eval",
            "--controller",
            "lqr",
            "--task",
            "velocity",
            "--level",
            "1",
            "--trials",
            "2",
            "--seed",
            "4",
            "--model",
            str(robot_xml),
            "--velocity-reset",
            "rest",
            "--json",
            str(out),
            "--no-progress",
        ]
    )
    assert rc == 0
    j = json.loads(out.read_text())
    assert j["velocity_reset"] == "rest" and j["cells"]["velocity/1"]["success_rate"] == 100.0
    assert "(this model, rest reset)" in capsys.readouterr().out


def test_evaluate_runs_the_trials_of_the_chosen_reset(robot_xml):
    import numpy as np

    m = mujoco.MjModel.from_xml_path(str(robot_xml))
    f = lqr_factory(m)
    rest = evaluate(robot_xml, f, ["velocity"], [1], trials=2, seed=4, workers=1, progress=False, velocity_reset="rest")
    roll = evaluate(robot_xml, f, ["velocity"], [1], trials=2, seed=4, workers=1, progress=False)
    r_rest, r_roll = rest["_results"][("velocity", 1)], roll["_results"][("velocity", 1)]
    assert all(r.spec.v == (0.0, 0.0) and r.spec.velocity_reset == "rest" for r in r_rest)
    assert all(r.spec.velocity_reset == "rolling" for r in r_roll) and any(
        abs(x) > 0.05 for r in r_roll for x in r.spec.v
    )
    # the first recorded velocity follows the reset: near rest versus the sampled initial velocity
    v0_rest = max(float(np.abs(r.v_body[0]).max()) for r in r_rest)
    v0_roll = max(float(np.abs(r.v_body[0]).max()) for r in r_roll)
    assert v0_rest < 0.05 < v0_roll
    c = rest["cells"]["velocity/1"]
    e = np.concatenate([(r.v_body - np.asarray(r.spec.command[:2])) * 100.0 for r in r_rest])
    assert np.array(c["std"][:2]) ** 2 + np.array(c["mean"][:2]) ** 2 == pytest.approx((e**2).mean(0), rel=1e-9)
