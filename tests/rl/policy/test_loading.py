"""Trained-policy loading: mismatches are refused in one line; a good policy runs through ballbot eval."""

from __future__ import annotations

import json
import shutil

import gymnasium as gym
import mujoco
import numpy as np
import pytest

from ballbot.cli import main
from rl.policy.loading import PolicyError, controller_factory, load_policy
from rl.training.config import EnvOptions, ModelSource, PPOSettings, SessionOptions, TrainConfig
from rl.training.ppo import train

EASY = dict(horizon=100, tilt_deg=0.0, random_arms=False, settle_steps=10)


@pytest.fixture(scope="module")
def policies(tmp_path_factory, robot_xml):
    root = tmp_path_factory.mktemp("pol")
    for task in ("velocity", "station"):
        train(
            TrainConfig(
                task,
                root / task,
                steps=128,
                seed=0,
                models=ModelSource(model=str(robot_xml)),
                env=EnvOptions(overrides=EASY),
                ppo=PPOSettings(n_steps=128, batch_size=64, n_epochs=1),
                session=SessionOptions(n_envs=1, progress=False, subproc=False),
            )
        )
    return root


def _copy(policies, task, tmp_path):
    d = tmp_path / task
    shutil.copytree(policies / task, d)
    return d


def _one_line(excinfo) -> str:
    msg = str(excinfo.value)
    assert "\n" not in msg
    return msg


def test_good_policy_loads_and_acts(policies, robot_xml):
    m = mujoco.MjModel.from_xml_path(str(robot_xml))
    pol = load_policy(policies / "velocity", "velocity", m)
    a = pol.action(np.zeros(16, np.float32))
    assert a.shape == (3,) and np.all(np.abs(a) <= 1)
    fac = controller_factory(policies / "station" / "policy.zip", "station", m)
    import pickle

    assert pickle.loads(pickle.dumps(fac)).task == "station"


def test_wrong_task_refused(policies, robot_xml):
    m = mujoco.MjModel.from_xml_path(str(robot_xml))
    with pytest.raises(PolicyError) as e:
        controller_factory(policies / "velocity", "station", m)
    assert "trained for task 'velocity', not 'station'" in _one_line(e)


def test_observation_size_mismatch_refused(policies, tmp_path):
    d = _copy(policies, "velocity", tmp_path)
    shutil.copy(policies / "station" / "policy.zip", d / "policy.zip")  # 17-dim policy in a velocity dir
    with pytest.raises(PolicyError) as e:
        load_policy(d, "velocity")
    assert "observation size 17 does not match task 'velocity' (16 expected" in _one_line(e)


def test_action_size_mismatch_refused(policies, tmp_path):
    from stable_baselines3 import PPO

    d = _copy(policies, "velocity", tmp_path)

    class TwoWheels(gym.Env):
        observation_space = gym.spaces.Box(-np.inf, np.inf, (16,), np.float32)
        action_space = gym.spaces.Box(-1, 1, (2,), np.float32)

    PPO("MlpPolicy", TwoWheels(), n_steps=64, batch_size=64, device="cpu").save(str(d / "policy.zip"))
    with pytest.raises(PolicyError) as e:
        load_policy(d, "velocity")
    assert "action size 2" in _one_line(e)


def test_missing_normalization_refused(policies, tmp_path):
    d = _copy(policies, "station", tmp_path)
    (d / "vecnormalize.pkl").unlink()
    with pytest.raises(PolicyError) as e:
        load_policy(d, "station")
    assert "missing observation normalization file vecnormalize.pkl" in _one_line(e)


def test_model_torque_limit_mismatch_refused(policies, tmp_path, robot_xml):
    d = _copy(policies, "station", tmp_path)
    cfg = json.loads((d / "config.json").read_text())
    cfg["torque_limit"] = 9.0
    (d / "config.json").write_text(json.dumps(cfg))
    m = mujoco.MjModel.from_xml_path(str(robot_xml))
    with pytest.raises(PolicyError) as e:
        load_policy(d, "station", m)
    assert "exceeds the model's wheel ctrlrange" in _one_line(e)


def test_cli_eval_runs_policy_and_refuses_mismatch(policies, robot_xml, tmp_path, capsys):
    out = tmp_path / "e.json"
    rc = main(
        [
            "eval",
            "--controller",
            str(policies / "station"),
            "--task",
            "station",
            "--level",
            "1",
            "--trials",
            "2",
            "--model",
            str(robot_xml),
            "--json",
            str(out),
            "--no-progress",
            "--workers",
            "2",
        ]
    )
    assert rc == 0
    cell = json.loads(out.read_text())["cells"]["station/1"]
    assert cell["trials"] == 2 and len(cell["per_trial"]) == 2  # forked workers run the numpy actor
    capsys.readouterr()
    rc = main(
        [
            "eval",
            "--controller",
            str(policies / "station"),
            "--task",
            "velocity",
            "--level",
            "1",
            "--model",
            str(robot_xml),
        ]
    )
    err = capsys.readouterr().err.strip().splitlines()
    assert rc == 2 and len(err) == 1 and "not 'velocity'" in err[0]


def test_cli_train_needs_a_model(tmp_path, capsys):
    rc = main(["train", "--task", "velocity", "--out", str(tmp_path / "x"), "--steps", "10"])
    err = capsys.readouterr().err.strip().splitlines()
    assert rc == 2 and len(err) == 1 and "--model" in err[0]


def test_numpy_actor_matches_sb3_predict(policies, record_property):
    from stable_baselines3 import PPO

    pol = load_policy(policies / "velocity", "velocity")
    agent = PPO.load(str(policies / "velocity" / "policy.zip"), device="cpu")
    rng = np.random.default_rng(0)
    errors = []
    for _ in range(5):
        obs = rng.normal(0, 1, 16).astype(np.float32)
        ref, _ = agent.predict(pol.normalize(obs).astype(np.float32), deterministic=True)
        errors.append(float(np.abs(pol.action(obs) - np.clip(ref, -1, 1)).max()))
    record_property("numpy_vs_sb3_action_error", max(errors))
    print(f"numpy actor vs sb3 {max(errors):.3g}")
    assert max(errors) < 1.5e-8  # float32 rounding: measured 3.65e-9 (2026-12-25); 4x (was 1e-5)
