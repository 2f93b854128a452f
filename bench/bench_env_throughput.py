"""Environment steps per second of the PPO training envs: one process, and a SubprocVecEnv on all cores.

    python bench/bench_env_throughput.py                      # both tasks, 20 s per measurement
    python bench/bench_env_throughput.py --task station --seconds 60 --envs 8

One step = one 100 Hz control step (5 physics steps of 0.002 s) on the roller-level robot with
the virtual ball joint (the training model), including resets, domain randomization, gyro noise
and the reward terms. Actions: small noise N(0, 0.1) (episodes end by falling after about
0.5-1 s, as early in training, so resets are part of the figure), or ``--random`` for uniform
actions in [-1, 1]. Reported: steps/s, resets, and the machine's load average at the end
(the figure depends on what else runs).
"""

from __future__ import annotations

import argparse
import os
import time

import numpy as np

from rl.envs.config import EnvConfig
from rl.envs.env import BallbotEnv, default_model_path


def _policy(obs: np.ndarray, task: str, rng: np.random.Generator, random: bool) -> np.ndarray:
    """Uniform [-1, 1] or N(0, 0.1) actions (the observation is not used)."""
    if random:
        return rng.uniform(-1, 1, 3)
    return np.clip(rng.normal(0.0, 0.1, 3), -1, 1)


def bench_single(task: str, seconds: float, random: bool, model: str) -> dict:
    env = BallbotEnv(task, EnvConfig(task=task, model_path=model))
    rng = np.random.default_rng(0)
    obs, _ = env.reset(seed=0)
    n = resets = 0
    t0 = time.perf_counter()
    while time.perf_counter() - t0 < seconds:
        obs, _, term, trunc, _ = env.step(_policy(obs, task, rng, random))
        n += 1
        if term or trunc:
            obs, _ = env.reset()
            resets += 1
    dt = time.perf_counter() - t0
    return {"steps_per_s": n / dt, "steps": n, "resets": resets, "mean_episode": n / max(resets, 1)}


def bench_vec(task: str, seconds: float, n_envs: int, random: bool, model: str) -> dict:
    from stable_baselines3.common.vec_env import SubprocVecEnv

    from rl.training.ppo import EnvFactory

    cfg = EnvConfig(task=task, model_path=model).to_json()
    venv = SubprocVecEnv([EnvFactory(cfg, 1000 * k) for k in range(n_envs)])
    rng = np.random.default_rng(0)
    venv.reset()
    n = 0
    t0 = time.perf_counter()
    while time.perf_counter() - t0 < seconds:
        a = rng.uniform(-1, 1, (n_envs, 3)) if random else np.clip(rng.normal(0, 0.1, (n_envs, 3)), -1, 1)
        venv.step(a)
        n += n_envs
    dt = time.perf_counter() - t0
    venv.close()
    return {"steps_per_s": n / dt, "steps": n, "envs": n_envs}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--task", choices=("velocity", "station", "both"), default="both")
    ap.add_argument("--seconds", type=float, default=20.0)
    ap.add_argument("--envs", type=int, default=None, help="vec env size (default: all cores)")
    ap.add_argument("--random", action="store_true", help="uniform random actions instead of small noise")
    ap.add_argument("--model", default=None, help="training MJCF (default: generated, with the virtual joint)")
    a = ap.parse_args()
    model = a.model or default_model_path(True)
    n_envs = a.envs or os.cpu_count() or 1
    tasks = ("velocity", "station") if a.task == "both" else (a.task,)
    print(f"cpus {os.cpu_count()}, model {model}, actions {'uniform [-1, 1]' if a.random else 'N(0, 0.1)'}")
    for task in tasks:
        s = bench_single(task, a.seconds, a.random, model)
        print(
            f"{task:8s} 1 process : {s['steps_per_s']:7.0f} env steps/s ({s['steps']} steps, {s['resets']} resets, "
            f"mean episode {s['mean_episode']:.0f} steps)"
        )
        v = bench_vec(task, a.seconds, n_envs, a.random, model)
        print(f"{task:8s} {n_envs} envs    : {v['steps_per_s']:7.0f} env steps/s (SubprocVecEnv, {v['steps']} steps)")
    print(f"load average at the end: {os.getloadavg()[0]:.1f}")


if __name__ == "__main__":
    main()
