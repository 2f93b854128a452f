"""``ballbot sweep``: spec checks in one line, the plan, the budget refused before anything runs, --dry-run,
and one tiny sweep of two runs through a local Ray (trained, evaluated, tabulated; a rerun skips them)."""

from __future__ import annotations

import json
import os
from pathlib import Path

import pytest

from ballbot.cli import main
from ballbot.sweep import train_options
from rl.training.sweep import MAX_STEPS_PER_POLICY, parse_spec, plan

TINY = {
    "task": "velocity",
    "steps": 256,
    "envs": 1,
    "n_steps": 256,
    "settle_steps": 20,
    "checkpoint_minutes": 0,
}


def _toml_value(v) -> str:
    return json.dumps(v)  # numbers, strings, booleans and (nested) lists read the same in TOML


def write_spec(path: Path, train: dict, sweep: dict, evaluation: dict, **top) -> Path:
    """A TOML spec (or JSON for a .json path)."""
    if path.suffix == ".json":
        path.write_text(json.dumps({**top, "train": train, "sweep": sweep, "eval": evaluation}))
        return path
    lines = [f"{k} = {_toml_value(v)}" for k, v in top.items()]
    for name, table in (("train", train), ("sweep", sweep), ("eval", evaluation)):
        lines.append(f"[{name}]")
        lines += [f"{k} = {_toml_value(v)}" for k, v in table.items()]
    path.write_text("\n".join(lines) + "\n")
    return path


@pytest.fixture()
def base(robot_xml) -> dict:
    return {**TINY, "model": str(robot_xml)}


@pytest.mark.parametrize(
    "change, expected",
    [
        ({"top": {"budget": 2}}, "unknown key 'budget'"),
        ({"train": {"learnin_rate": 1e-3}}, "unknown key 'train.learnin_rate'"),
        ({"train": {"steps": "many"}}, "train.steps must be an int (got 'many')"),
        ({"train": {"task": "dance"}}, "train.task must be one of velocity, station"),
        ({"train": {"steps": MAX_STEPS_PER_POLICY + 1}}, "over the per-policy budget of 4e6 steps"),
        ({"train": {"time_limit": 60.0}}, "train.time_limit is not a sweep option"),
        ({"train": {"learning_rate": -1.0}}, "run seed0: --learning-rate must be positive"),
        ({"train": {"n_steps": 0}}, "run seed0: --n-steps must be at least 1"),
        ({"sweep": {"ablation": ["none", "more-noise"]}}, "unknown ablation 'more-noise' in sweep.ablation"),
        ({"sweep": {"seed": [0, 0]}}, "sweep.seed lists 0 twice"),
        ({"sweep": {"seed": [0, 2**32]}}, "sweep.seed values must be at most 2**32 - 1 = 4294967295"),
        (
            {"sweep": {"floor_slide": [[0.6, 1.2], [0.6000001, 1.2]]}},
            "two runs would both be named seed0_floor0.6-1.2 (floor_slide [0.6, 1.2] and [0.6000001, 1.2])",
        ),
        (
            {"sweep": {"ablation": [["arm-obs", "tanh-reward"], "none", ["tanh-reward", "arm-obs"]]}},
            'sweep.ablation lists ["arm-obs", "tanh-reward"] and ["tanh-reward", "arm-obs"]: the same ablations',
        ),
        ({"sweep": {"ablation": [["arm-obs", "arm-obs"]]}}, "names an ablation twice"),
        ({"sweep": {"floor_slide": [[1.2, 0.6]]}}, "sweep.floor_slide range [1.2, 0.6] must have 0 <= low <= high"),
        ({"sweep": {"wheel_coulomb": [0.1]}}, "sweep.wheel_coulomb values are [low, high] ranges"),
        ({"sweep": {"speed": [1]}}, "unknown axis 'sweep.speed'"),
        ({"eval": {"levels": [1, 5]}}, "eval.levels: level 5 is out of range (1-4)"),
        ({"eval": {"trials": 0}}, "eval.trials must be an integer of at least 1"),
        ({"eval": {"horizon": 10}}, "unknown key 'eval.horizon'"),
        ({"json": True, "eval": {"velocity_reset": "spin"}}, "eval.velocity_reset must be one of rolling"),
    ],
)
def test_bad_spec_is_one_line_and_exit_2(tmp_path, base, one_line_error, change, expected):
    train = {**base, **change.get("train", {})}
    sweep = {"seed": [0, 1], **change.get("sweep", {})}
    evaluation = {"levels": [1], "trials": 1, **change.get("eval", {})}
    name = "s.json" if change.get("json") else "s.toml"
    spec = write_spec(tmp_path / name, train, sweep, evaluation, **change.get("top", {}))
    err = one_line_error(["sweep", str(spec), "--out", str(tmp_path / "out"), "--budget-hours", "1", "--dry-run"])
    assert expected in err, err
    assert not (tmp_path / "out").exists()


def test_train_seed_out_of_the_trainers_range_is_refused_in_the_dry_run(tmp_path, base, one_line_error):
    spec = write_spec(tmp_path / "s.toml", {**base, "seed": 2**32}, {"ablation": ["none"]}, {"levels": 1, "trials": 1})
    err = one_line_error(["sweep", str(spec), "--out", str(tmp_path / "out"), "--budget-hours", "1", "--dry-run"])
    assert "run none: --seed must be at most 2**32 - 1 = 4294967295 (got 4294967296)" in err, err


def test_no_budget_is_refused(tmp_path, base, one_line_error):
    spec = write_spec(tmp_path / "s.toml", base, {"seed": [0]}, {"levels": 1, "trials": 1})
    err = one_line_error(["sweep", str(spec), "--out", str(tmp_path / "out"), "--dry-run"])
    assert "give --budget-hours H or budget_hours in the spec" in err


def test_plan_is_the_cartesian_product(tmp_path, base):
    raw = {
        "train": base,
        "sweep": {
            "seed": [0, 1],
            "ablation": ["none", "w/o-imu-noise", ["arm-obs", "tanh-reward"]],
            "floor_slide": [[0.6, 1.2], [0.8, 1.0]],
            "wheel_coulomb": [[0.08, 0.12]],
        },
        "eval": {"levels": [1, 3], "trials": 2},
    }
    runs = plan(parse_spec(raw, str(tmp_path / "s.toml"), train_options()))
    assert len(runs) == 2 * 3 * 2 * 1 and len({r.name for r in runs}) == len(runs)
    assert runs[0].name == "seed0_none_floor0.6-1.2_wheel0.08-0.12"
    assert runs[3].name == "seed0_wo-imu-noise_floor0.8-1_wheel0.08-0.12"
    assert runs[4].name == "seed0_arm-obs+tanh-reward_floor0.6-1.2_wheel0.08-0.12"
    assert runs[-1].name == "seed1_arm-obs+tanh-reward_floor0.8-1_wheel0.08-0.12"
    r = runs[4]
    assert r.options["seed"] == 0 and r.options["ablation"] == ["arm-obs", "tanh-reward"]
    assert r.options["steps"] == 256 and r.options["model"] == base["model"]
    assert r.friction == {"floor_slide": [0.6, 1.2], "wheel_coulomb": [0.08, 0.12]}
    assert runs[0].options["ablation"] == []


def test_over_budget_is_refused_with_the_numbers_before_anything_runs(tmp_path, base, one_line_error, monkeypatch):
    monkeypatch.setattr(os, "cpu_count", lambda: 2)
    train = {**base, "steps": MAX_STEPS_PER_POLICY, "envs": 8, "n_steps": 2048}
    spec = write_spec(tmp_path / "s.toml", train, {"seed": [0, 1, 2]}, {"levels": [1], "trials": 1}, throughput=500)
    out = tmp_path / "out"
    err = one_line_error(["sweep", str(spec), "--out", str(out), "--budget-hours", "2.5"])
    # 3 x 4e6 / 500 = 24000 s; evaluation: 3 x 1000 steps at 500 / 0.3 env steps/s = 1.8 s
    assert err == (
        "ballbot sweep: error: sweep needs ~6.7 h (3 runs x 4e6 steps at 500 steps/s, 1 slot, "
        "+ 2 s evaluation) but --budget-hours is 2.5"
    )
    assert not out.exists()  # no runs/, no results


def test_dry_run_prints_the_plan_and_the_measured_estimate(tmp_path, base, capsys):
    spec = write_spec(
        tmp_path / "s.toml", base, {"seed": [0], "floor_slide": [[0.6, 1.2], [0.9, 1.0]]}, {"levels": 1, "trials": 1}
    )
    out = tmp_path / "out"
    assert main(["sweep", str(spec), "--out", str(out), "--budget-hours", "1", "--dry-run"]) == 0
    text = capsys.readouterr().out
    assert "2 runs, 0 done, 2 to run" in text and "seed0_floor0.9-1: to run" in text
    assert "estimate: ~" in text and "env steps/s in this process" in text and "dry run: nothing started" in text
    assert not out.exists()


def test_tiny_sweep_on_local_ray_then_rerun_skips_it(tmp_path, base, capsys):
    spec = write_spec(
        tmp_path / "s.toml",
        base,
        {"seed": [0, 1], "wheel_coulomb": [[0.05, 0.15]]},
        {"levels": [1], "trials": 1},
        budget_hours=1,
    )
    out = tmp_path / "sweep"
    assert main(["sweep", str(spec), "--out", str(out)]) == 0
    capsys.readouterr()
    res = json.loads((out / "results.json").read_text())
    assert [r["name"] for r in res["runs"]] == ["seed0_wheel0.05-0.15", "seed1_wheel0.05-0.15"]
    for seed, r in enumerate(res["runs"]):
        assert r["status"] == "done" and r["error"] is None, r
        assert r["options"]["seed"] == seed and r["options"]["steps"] == 256 and r["steps"] >= 256
        assert r["train"]["seed"] == seed and r["train"]["env"]["friction"]["wheel_coulomb"] == [0.05, 0.15]
        assert r["train"]["env"]["friction"]["floor_slide"] == [0.6, 1.2]  # the paper's, not swept
        assert "replaced: wheel_coulomb [0.05, 0.15]" in r["train"]["friction_randomization"]
        cell = r["eval"]["cells"]["velocity/1"]
        assert cell["trials"] == 1 and 0 <= cell["success_rate"] <= 100 and cell["per_trial"][0]["steps"] > 0
        assert r["train_wall_s"] > 0 and (out / r["run_dir"] / "policy.zip").is_file()
    md = (out / "results.md").read_text()
    assert md.count("| done |") == 2 and "L1 success (%)" in md
    assert not list(out.glob(".*partial*"))

    # a run that failed (here: its record says so and its policy is gone) is rerun; the done one is skipped
    seed0, seed1 = (out / "runs" / r["name"] for r in res["runs"])
    mtime = (seed0 / "policy.zip").stat().st_mtime_ns
    res["runs"][1].update(status="failed", error="killed")
    (out / "results.json").write_text(json.dumps(res))
    (seed1 / "policy.zip").unlink()
    assert main(["sweep", str(spec), "--out", str(out)]) == 0
    assert "2 runs, 1 done, 1 to run" in capsys.readouterr().out
    again = json.loads((out / "results.json").read_text())
    assert [r["status"] for r in again["runs"]] == ["done", "done"] and again["runs"][0] == res["runs"][0]
    assert (seed0 / "policy.zip").stat().st_mtime_ns == mtime and (seed1 / "policy.zip").is_file()

    # the same spec again: both runs are done, nothing is started
    assert main(["sweep", str(spec), "--out", str(out)]) == 0
    assert "2 runs, 2 done, 0 to run" in capsys.readouterr().out
    assert json.loads((out / "results.json").read_text())["runs"] == again["runs"]

    # another spec on the same DIR is refused
    other = write_spec(tmp_path / "o.toml", base, {"seed": [5]}, {"levels": [1], "trials": 1}, budget_hours=1)
    assert main(["sweep", str(other), "--out", str(out), "--dry-run"]) == 2
    assert "holds another sweep" in capsys.readouterr().err
