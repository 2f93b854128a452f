"""A short PPO run (the paper's algorithm, tiny budget) beats a random and a zero-torque policy."""

from __future__ import annotations

import json

import numpy as np

from rl.envs.config import EnvConfig
from rl.envs.env import BallbotEnv
from rl.policy.loading import load_policy
from rl.training.config import EnvOptions, ModelSource, PPOSettings, SessionOptions, TrainConfig
from rl.training.ppo import train

EASY = dict(horizon=200, tilt_deg=0.0, random_arms=False, settle_steps=20)


def _mean_return(env: BallbotEnv, act, episodes: int = 6) -> float:
    out = []
    for k in range(episodes):
        obs, _ = env.reset(seed=100 + k)
        total = 0.0
        for _ in range(200):
            obs, r, term, trunc, _ = env.step(act(obs))
            total += r
            if term or trunc:
                break
        out.append(total)
    return float(np.mean(out))


def test_short_training_improves_over_random_policy(tmp_path, robot_xml):
    out = tmp_path / "run"
    cfg = train(
        TrainConfig(
            "velocity",
            out,
            steps=6144,
            seed=0,
            models=ModelSource(model=str(robot_xml)),
            env=EnvOptions(overrides=EASY),
            ppo=PPOSettings(n_steps=512, batch_size=128, n_epochs=5, learning_rate=1e-3),
            session=SessionOptions(n_envs=2, progress=False, subproc=False),
        )
    )
    for f in ("policy.zip", "vecnormalize.pkl", "config.json", "learning_curve.png", "progress.csv"):
        assert (out / f).exists(), f
    saved = json.loads((out / "config.json").read_text())
    assert saved["steps_done"] >= 6144 and saved["obs_dim"] == 16 and saved["torque_limit"] == 5.5
    prov = saved["provenance"]
    assert len(prov["train_model"]["sha256"]) == 64 and len(prov["eval_model"]["sha256"]) == 64
    assert "virtual_ball_joint" in (out / "models" / "train_vj.xml").read_text()
    pol = load_policy(out, "velocity")
    env = BallbotEnv("velocity", EnvConfig.from_json(cfg["env"]))
    rng = np.random.default_rng(0)
    trained = _mean_return(env, pol.action)
    random = _mean_return(env, lambda o: rng.uniform(-1, 1, 3))
    zero = _mean_return(env, lambda o: np.zeros(3))
    assert trained > 1.5 * random and trained > zero, (trained, random, zero)


def test_resume_continues_to_total_steps(tmp_path, robot_xml):
    out = tmp_path / "run"
    session = SessionOptions(n_envs=1, progress=False, subproc=False)
    train(
        TrainConfig(
            "station",
            out,
            steps=256,
            seed=1,
            models=ModelSource(model=str(robot_xml)),
            env=EnvOptions(overrides=EASY),
            ppo=PPOSettings(n_steps=256, batch_size=64, n_epochs=1),
            session=session,
        )
    )
    cfg = train(TrainConfig("station", out, steps=512, resume=True, session=session))
    assert cfg["steps_done"] >= 512 and len(cfg["sessions"]) == 2
    assert cfg["env"]["horizon"] == 200  # the saved config is reused on resume
