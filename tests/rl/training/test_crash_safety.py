"""Crash safety of ``ballbot train``: existing runs, --force, SIGINT/SIGTERM, time checkpoints, option ranges."""

from __future__ import annotations

import hashlib
import json
import os
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from ballbot.cli import main
from rl.envs.env import BallbotEnv
from rl.training.config import CheckpointOptions, EnvOptions, ModelSource, PPOSettings, SessionOptions, TrainConfig
from rl.training.ppo import newest_checkpoint, train

ROOT = Path(__file__).resolve().parents[3]
TINY = dict(horizon=50, tilt_deg=0.0, random_arms=False, settle_steps=10)
PPO_TINY = PPOSettings(n_steps=64, batch_size=64, n_epochs=1)
IN_PROCESS = SessionOptions(n_envs=1, progress=False, subproc=False)  # one env, no progress bar, no workers
IN_PROCESS_AS_RUN = SessionOptions(progress=False, subproc=False)  # a resume: the run's own number of envs


def _snapshot(d: Path) -> dict[str, tuple[str, int] | None]:
    """Every path under ``d``: sha256 and mtime [ns] of files, None for folders."""
    out: dict[str, tuple[str, int] | None] = {}
    for p in sorted(d.rglob("*")):
        rel = str(p.relative_to(d))
        out[rel] = (hashlib.sha256(p.read_bytes()).hexdigest(), p.stat().st_mtime_ns) if p.is_file() else None
    return out


def _cli_train(*args: str) -> list[str]:
    return ["train", "--task", "velocity", "--settle-steps", "10", "--no-progress", *args]


def _err_lines(capsys) -> list[str]:
    return capsys.readouterr().err.strip().splitlines()


@pytest.fixture(scope="module")
def base_run(tmp_path_factory, robot_xml) -> Path:
    """A finished 128-step run with checkpoints at 64 and 128 steps."""
    out = tmp_path_factory.mktemp("base") / "run"
    train(
        TrainConfig(
            "velocity",
            out,
            steps=128,
            models=ModelSource(model=str(robot_xml)),
            env=EnvOptions(overrides=TINY),
            ppo=PPO_TINY,
            checkpoints=CheckpointOptions(every=64),
            session=IN_PROCESS,
        )
    )
    return out


@pytest.fixture()
def run_dir(base_run, tmp_path) -> Path:
    d = tmp_path / "run"
    shutil.copytree(base_run, d)
    return d


@pytest.mark.parametrize(
    "extra, words",
    [
        ([], ["holds a run (128 steps)", "use --resume to continue it or --force to replace it"]),
        (["--resume", "--force"], ["--resume", "--force", "give one of them"]),
        (["--force", "--envs", "0"], ["--envs must be at least 1 (got 0)"]),
        (["--force", "--model", "missing.xml"], ["--model missing.xml: no such file"]),
    ],
)
def test_refusal_leaves_the_run_unchanged(run_dir, robot_xml, capsys, extra, words):
    before = _snapshot(run_dir)
    model = [] if "--model" in extra else ["--model", str(robot_xml)]
    rc = main(_cli_train(*model, "--out", str(run_dir), "--steps", "256", "--envs", "1", *extra))
    err = _err_lines(capsys)
    assert rc == 2 and len(err) == 1, err
    assert err[0].startswith("ballbot train: error: ") and all(w in err[0] for w in words), err
    assert _snapshot(run_dir) == before


def test_checkpoints_alone_are_a_run(run_dir, robot_xml, capsys):
    for f in ("policy.zip", "vecnormalize.pkl", "config.json", "progress.csv", "learning_curve.png"):
        (run_dir / f).unlink()
    shutil.rmtree(run_dir / "tb")
    rc = main(_cli_train("--model", str(robot_xml), "--out", str(run_dir), "--steps", "256"))
    err = _err_lines(capsys)
    assert rc == 2 and len(err) == 1 and "holds a run (128 steps)" in err[0], err


def test_force_replaces_the_run(run_dir, robot_xml, capsys):
    (run_dir / "val" / "64").mkdir(parents=True)
    (run_dir / "val" / "64" / "val_L1.json").write_text("{}")
    (run_dir / "notes.txt").write_text("kept")
    args = ["--model", str(robot_xml), "--out", str(run_dir), "--steps", "256", "--envs", "1", "--n-steps", "128"]
    rc = main(_cli_train(*args, "--seed", "3", "--checkpoint-every", "1000000", "--force"))
    assert rc == 0, capsys.readouterr().err
    assert not (run_dir / "checkpoints").exists() and not (run_dir / "val").exists()
    assert (run_dir / "notes.txt").read_text() == "kept"  # only the run's own files go
    assert len(list((run_dir / "tb").glob("run_*"))) == 1
    steps = [int(line.split(",")[0]) for line in (run_dir / "progress.csv").read_text().splitlines()[1:]]
    assert steps == [128, 256]  # the old run logged 64 and 128
    cfg = json.loads((run_dir / "config.json").read_text())
    assert cfg["steps_done"] == 256 and cfg["seed"] == 3 and len(cfg["sessions"]) == 1
    assert cfg["interrupted"] is None and (run_dir / "learning_curve.png").exists()


def _wait_for_rollout(proc: subprocess.Popen, out: Path, timeout: float = 180.0) -> None:
    """Until the first rollout is logged (tb/run_*/progress.csv has a row)."""
    t0 = time.monotonic()
    while time.monotonic() - t0 < timeout:
        assert proc.poll() is None, proc.communicate()
        for f in out.glob("tb/run_*/progress.csv"):
            if len(f.read_text().splitlines()) >= 2:
                return
        time.sleep(0.2)
    proc.kill()
    raise AssertionError("training did not start stepping")


@pytest.mark.parametrize(
    "sig, code, group, envs",
    [pytest.param(signal.SIGINT, 130, True, "2", marks=pytest.mark.slow), (signal.SIGTERM, 143, False, "1")],
)
def test_signal_saves_a_resumable_run(tmp_path, robot_xml, capsys, sig, code, group, envs):
    """Ctrl-C reaches the whole process group (trainer and SubprocVecEnv workers); SIGTERM the trainer.

    Both are resumable; the resume runs for SIGINT only, and in this process."""
    out = tmp_path / "run"
    env = {**os.environ, "PYTHONPATH": os.pathsep.join(filter(None, [str(ROOT), os.environ.get("PYTHONPATH")]))}
    cmd = _cli_train("--model", str(robot_xml), "--out", str(out), "--steps", "1000000", "--envs", envs)
    proc = subprocess.Popen(
        [sys.executable, "-m", "ballbot.cli", *cmd, "--n-steps", str(512 // int(envs))],
        cwd=ROOT,
        env=env,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        start_new_session=True,
    )
    try:
        _wait_for_rollout(proc, out)
        (os.killpg if group else os.kill)(proc.pid, sig)
        stdout, stderr = proc.communicate(timeout=120)
    finally:
        if proc.poll() is None:
            os.killpg(proc.pid, signal.SIGKILL)
    assert proc.returncode == code, stderr
    assert "Traceback" not in stdout + stderr and stdout == ""
    err = stderr.strip().splitlines()
    assert len(err) == 1, err
    cfg = json.loads((out / "config.json").read_text())
    done = cfg["steps_done"]
    name = signal.Signals(sig).name
    assert err[0] == (
        f"ballbot train: interrupted by {name} after {done} steps; saved policy.zip, vecnormalize.pkl "
        f"and config.json in {out} (--resume continues it)"
    )
    assert done >= 512 and cfg["interrupted"]["signal"] == name and cfg["interrupted"]["steps_done"] == done
    assert cfg["sessions"][-1]["interrupted"] == name and (out / "policy.zip").exists()
    assert not list(out.glob(".*.partial.*"))
    for _ in range(50):  # the workers and the fork server ended with the trainer
        try:
            os.killpg(proc.pid, 0)
        except ProcessLookupError:
            break
        time.sleep(0.1)
    else:
        raise AssertionError("processes of the training run are still alive")
    if sig != signal.SIGINT:
        return
    rc = main(
        [
            "train",
            "--task",
            "velocity",
            "--out",
            str(out),
            "--resume",
            "--steps",
            str(done + 256),
            "--envs",
            "1",
            "--no-progress",
        ]
    )
    assert rc == 0, capsys.readouterr().err
    cfg = json.loads((out / "config.json").read_text())
    assert cfg["interrupted"] is None and len(cfg["sessions"]) == 2
    assert cfg["sessions"][1]["resumed_from"] == "policy.zip"
    assert cfg["steps_done"] == done + cfg["sessions"][1]["steps"] >= done + 256


def test_time_interval_checkpoints(tmp_path, robot_xml):
    out = tmp_path / "run"
    train(
        TrainConfig(
            "velocity",
            out,
            steps=512,
            models=ModelSource(model=str(robot_xml)),
            env=EnvOptions(overrides=TINY),
            ppo=PPO_TINY,
            checkpoints=CheckpointOptions(every=1_000_000, minutes=0.001),  # 60 ms
            session=IN_PROCESS,
        )
    )
    zips = sorted((out / "checkpoints").glob("ppo_*_steps.zip"))
    assert zips, "no time-interval checkpoint"
    for z in zips:
        steps = int(z.name.split("_")[1])
        assert 0 < steps <= 512 and (out / "checkpoints" / f"ppo_vecnormalize_{steps}_steps.pkl").exists()


def test_resume_after_a_kill_continues_from_the_newest_checkpoint(run_dir):
    # what a first session killed after its 64-step checkpoint leaves: the config written at its start
    (run_dir / "policy.zip").unlink()
    (run_dir / "vecnormalize.pkl").unlink()
    for f in (run_dir / "checkpoints").glob("*_128_steps.*"):
        f.unlink()
    cfg = json.loads((run_dir / "config.json").read_text())
    (run_dir / "config.json").write_text(json.dumps({**cfg, "steps_done": 0, "wall_s": 0.0, "sessions": []}))
    cfg = train(TrainConfig("velocity", run_dir, steps=256, resume=True, session=IN_PROCESS_AS_RUN))
    assert cfg["sessions"][-1]["resumed_from"] == "checkpoints/ppo_64_steps.zip"
    assert cfg["steps_done"] == 256 and cfg["sessions"][-1]["steps"] == 192
    steps = [int(line.split(",")[0]) for line in (run_dir / "progress.csv").read_text().splitlines()[1:]]
    assert steps == [64, 128, 192, 256]  # the killed session's row at 128 is dropped


def test_a_crash_keeps_a_checkpoint(run_dir, monkeypatch):
    calls = {"n": 0}
    step = BallbotEnv.step

    def failing_step(self, action):
        calls["n"] += 1
        if calls["n"] > 100:
            raise RuntimeError("simulated crash")
        return step(self, action)

    monkeypatch.setattr(BallbotEnv, "step", failing_step)
    with pytest.raises(RuntimeError, match="simulated crash"):
        every = CheckpointOptions(every=10**6)
        train(TrainConfig("velocity", run_dir, steps=1024, resume=True, checkpoints=every, session=IN_PROCESS_AS_RUN))
    monkeypatch.undo()
    steps, policy, _ = newest_checkpoint(run_dir)
    assert steps == 128 + 100  # the steps before the failing one
    cfg = train(TrainConfig("velocity", run_dir, steps=320, resume=True, session=IN_PROCESS_AS_RUN))
    assert cfg["sessions"][-1]["resumed_from"] == f"checkpoints/{policy.name}" and cfg["steps_done"] >= 320


@pytest.mark.parametrize(
    "extra, words",
    [
        (["--envs", "0"], "--envs must be at least 1 (got 0)"),
        (["--envs", "-3"], "--envs must be at least 1 (got -3)"),
        (["--steps", "0"], "--steps must be at least 1 (got 0)"),
        (["--n-steps", "0"], "--n-steps must be at least 1 (got 0)"),
        (["--n-steps", "1", "--envs", "1"], "--n-steps x --envs at least 2"),
        (["--seed", "-1"], "--seed must be at least 0"),
        (["--settle-steps", "-1"], "--settle-steps must be at least 0"),
        (["--checkpoint-every", "0"], "--checkpoint-every must be at least 1"),
        (["--checkpoint-minutes", "-1"], "--checkpoint-minutes must be 0 (off) or positive"),
        (["--time-limit", "0"], "--time-limit must be positive"),
        (["--sigma", "0"], "--sigma must be positive"),
    ],
)
def test_out_of_range_options_refused_before_writing(tmp_path, robot_xml, capsys, extra, words):
    out = tmp_path / "run"
    rc = main(["train", "--task", "velocity", "--model", str(robot_xml), "--out", str(out), "--no-progress", *extra])
    err = _err_lines(capsys)
    assert rc == 2 and len(err) == 1 and words in err[0], err
    assert not out.exists()


def test_foreign_files_of_a_run_name_are_never_overwritten(tmp_path, robot_xml, capsys):
    """A config.json that is not a training config, or a progress.csv, is refused like a run."""
    d = tmp_path / "mine"
    d.mkdir()
    (d / "config.json").write_text('{"mine": 1}')
    (d / "progress.csv").write_text("a,b\n")
    before = _snapshot(d)
    rc = main(_cli_train("--model", str(robot_xml), "--out", str(d), "--steps", "64", "--envs", "1"))
    err = _err_lines(capsys)
    assert rc == 2 and len(err) == 1 and "holds a run" in err[0], err
    assert _snapshot(d) == before
    rc = main(_cli_train("--out", str(d), "--resume", "--steps", "64"))
    err = _err_lines(capsys)
    assert rc == 2 and "not a ballbot train config" in err[0], err


def test_logs_of_an_unfinished_session_do_not_block_or_mix(tmp_path, robot_xml, capsys):
    """A session stopped before it wrote a run leaves tb/run_* only: a plain rerun starts clean."""
    d = tmp_path / "run"
    (d / "tb" / "run_1").mkdir(parents=True)
    (d / "tb" / "run_1" / "progress.csv").write_text("time/total_timesteps\n999999\n")
    args = ["--model", str(robot_xml), "--out", str(d), "--steps", "128", "--envs", "1", "--n-steps", "64"]
    rc = main(_cli_train(*args))
    assert rc == 0, capsys.readouterr().err
    assert not (d / "tb" / "run_1").exists() and len(list((d / "tb").glob("run_*"))) == 1
    steps = [int(line.split(",")[0]) for line in (d / "progress.csv").read_text().splitlines()[1:]]
    assert steps == [64, 128]


def test_force_keeps_a_model_given_from_the_run_itself(run_dir, capsys):
    """--force --model DIR/models/train_vj.xml: the model the new run starts from is not replaced."""
    model = run_dir / "models" / "train_vj.xml"
    digest = hashlib.sha256(model.read_bytes()).hexdigest()
    args = ["--model", str(model), "--out", str(run_dir), "--steps", "64", "--envs", "1", "--n-steps", "64"]
    rc = main(_cli_train(*args, "--force"))
    assert rc == 0, capsys.readouterr().err
    assert hashlib.sha256(model.read_bytes()).hexdigest() == digest
    cfg = json.loads((run_dir / "config.json").read_text())
    assert cfg["provenance"]["train_model"]["sha256"] == digest
    assert not list(run_dir.glob(".models-staged-*"))


def test_a_refused_force_leaves_no_staging_folder(run_dir, robot_xml, capsys):
    model = run_dir / "checkpoints" / "robot.xml"  # inside what --force would remove
    shutil.copy(robot_xml, model)
    before = {p for p in run_dir.iterdir()}
    rc = main(_cli_train("--model", str(model), "--out", str(run_dir), "--steps", "64", "--envs", "1", "--force"))
    err = _err_lines(capsys)
    assert rc == 2 and "--force would remove" in err[-1], err
    assert {p for p in run_dir.iterdir()} == before and model.exists()
