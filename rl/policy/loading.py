"""Load a trained PPO policy directory and run it as a benchmark :class:`rl.tasks.Controller`.

A policy directory (``ballbot train --out DIR``) holds ``policy.zip``, ``vecnormalize.pkl`` and
``config.json``. :func:`load_policy` refuses, with one line, a directory whose task, observation
size, action size or torque scaling does not match what the caller asks, or that lacks its
normalization file. The controller builds the same observation vector as the training env
(:func:`rl.envs.build_obs`) from the benchmark's sensors, normalizes it with the saved statistics
and applies the deterministic (mean) action scaled to the training torque limit.
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import mujoco
import numpy as np

from model_gen import names as N
from model_gen.names import ARM_JOINTS
from model_gen.rotations import euler_zyx, mat_from_quat, wrap_angle
from rl.envs.observation import OBS_DIM, build_obs, obs_dim
from rl.policy.artefacts import CONFIG_FILE, NORM_FILE, POLICY_FILE, load_normalization
from rl.tasks import Calibration, Observation, TrialSpec
from tribology.errors import BallbotError


class PolicyError(BallbotError):
    """A policy directory is missing a file or does not fit the task or model."""


@dataclass
class LoadedPolicy:
    """Actor network (torch), observation statistics and the training config."""

    config: dict[str, Any]
    layers: list[tuple[np.ndarray, np.ndarray]] | None  # actor MLP (W, b); tanh between, linear output
    obs_mean: np.ndarray
    obs_var: np.ndarray
    clip_obs: float
    epsilon: float

    def normalize(self, obs: np.ndarray) -> np.ndarray:
        return np.clip((obs - self.obs_mean) / np.sqrt(self.obs_var + self.epsilon), -self.clip_obs, self.clip_obs)

    def action(self, obs: np.ndarray) -> np.ndarray:
        """Deterministic (mean) action in [-1, 1] for a raw observation.

        Plain numpy: benchmark workers are forked from a parent that loaded torch, and torch
        must not run in a forked child (its thread pools deadlock there).
        """
        x = self.normalize(np.asarray(obs, float).reshape(-1))
        for k, (W, b) in enumerate(self.layers):
            x = W @ x + b
            if k < len(self.layers) - 1:
                x = np.tanh(x)
        return np.clip(x, -1.0, 1.0)


def _resolve(path: str | Path) -> Path:
    p = Path(path)
    if p.is_file() and p.name == POLICY_FILE:
        p = p.parent
    if not p.is_dir():
        raise PolicyError(f"{p}: not a policy directory (expected {POLICY_FILE}, {NORM_FILE}, {CONFIG_FILE})")
    return p


def policy_model_path(path: str | Path) -> Path | None:
    """The free-ball model a policy was trained for (its config's ``provenance.eval_model``), or None
    when the config does not name one that exists here (a repository-relative path is tried from the
    working directory and from the repository root)."""
    try:
        cfg = json.loads((_resolve(path) / CONFIG_FILE).read_text())
        rel = Path(cfg["provenance"]["eval_model"]["path"])
    except (OSError, ValueError, KeyError, TypeError, PolicyError):
        return None
    for p in (rel, Path(__file__).resolve().parents[2] / rel):
        if p.is_file():
            return p
    return None


def load_policy(path: str | Path, task: str | None = None, model: mujoco.MjModel | None = None) -> LoadedPolicy:
    """Load ``path`` (directory or its policy.zip); check it against ``task`` and ``model``."""
    import torch

    d = _resolve(path)
    for f in (POLICY_FILE, NORM_FILE, CONFIG_FILE):
        if not (d / f).exists():
            what = "observation normalization file" if f == NORM_FILE else "file"
            raise PolicyError(f"{d}: missing {what} {f}; the policy cannot be used without it")
    try:
        cfg = json.loads((d / CONFIG_FILE).read_text())
    except json.JSONDecodeError as exc:
        raise PolicyError(f"{d / CONFIG_FILE}: not valid JSON ({exc.msg})") from None
    ptask = cfg.get("task")
    if task is not None and ptask != task:
        raise PolicyError(f"{d}: policy was trained for task {ptask!r}, not {task!r}")
    arm_obs = bool(cfg.get("env", {}).get("arm_obs", False))
    want_obs = obs_dim(ptask, arm_obs) if ptask in OBS_DIM else None
    from stable_baselines3 import PPO

    try:
        agent = PPO.load(str(d / POLICY_FILE), device="cpu")
    except Exception as exc:  # zip/pickle errors come in many types
        raise PolicyError(f"{d / POLICY_FILE}: cannot be loaded as an SB3 PPO policy ({type(exc).__name__})") from None
    n_obs = int(np.prod(agent.observation_space.shape))
    n_act = int(np.prod(agent.action_space.shape))
    if want_obs is None or n_obs != want_obs or cfg.get("obs_dim") != n_obs:
        raise PolicyError(
            f"{d}: policy observation size {n_obs} does not match task {ptask!r} "
            f"({want_obs} expected{', arm-obs' if arm_obs else ''})"
        )
    if n_act != 3 or cfg.get("action_dim") != 3:
        raise PolicyError(f"{d}: policy action size {n_act}, the robot has 3 wheel motors")
    try:
        norm = load_normalization(d / NORM_FILE)
        mean, var = np.asarray(norm.obs_rms.mean, float), np.asarray(norm.obs_rms.var, float)
    except Exception as exc:
        raise PolicyError(f"{d / NORM_FILE}: not a VecNormalize file ({type(exc).__name__})") from None
    if mean.shape != (n_obs,):
        raise PolicyError(f"{d / NORM_FILE}: normalization of size {mean.size}, policy observation size {n_obs}")
    if model is not None:
        check_model(cfg, model, d)
    pol = agent.policy
    layers = []
    mods = list(pol.mlp_extractor.policy_net) + [pol.action_net]
    for mod in mods:
        if isinstance(mod, torch.nn.Linear):
            layers.append((mod.weight.detach().numpy().astype(float), mod.bias.detach().numpy().astype(float)))
        elif not isinstance(mod, torch.nn.Tanh):
            raise PolicyError(f"{d / POLICY_FILE}: actor layer {type(mod).__name__} is not the 64-64 tanh MLP")
    return LoadedPolicy(
        config=cfg,
        layers=layers,
        obs_mean=mean,
        obs_var=var,
        clip_obs=float(norm.clip_obs),
        epsilon=float(norm.epsilon),
    )


def check_model(cfg: dict[str, Any], m: mujoco.MjModel, where: Path | str = "policy") -> None:
    """Refuse a model whose wheel motors or arm joints do not match the policy's action/observation."""
    A = mujoco.mjtObj.mjOBJ_ACTUATOR
    wheels = [mujoco.mj_name2id(m, A, name) for name in N.WHEEL_ACTUATORS]
    if min(wheels) < 0:
        raise PolicyError(f"{where}: model lacks wheel_0_motor..wheel_2_motor for the policy's 3 actions")
    tau = float(cfg.get("torque_limit", 0.0))
    hi = np.abs(m.actuator_ctrlrange[wheels]).min() if all(m.actuator_ctrllimited[wheels]) else math.inf
    if tau <= 0 or tau > hi + 1e-9:
        raise PolicyError(f"{where}: policy torque limit {tau} N m exceeds the model's wheel ctrlrange {hi} N m")
    if cfg.get("env", {}).get("arm_obs"):
        J = mujoco.mjtObj.mjOBJ_JOINT
        if any(mujoco.mj_name2id(m, J, n) < 0 for n in ARM_JOINTS):
            raise PolicyError(f"{where}: arm-obs policy needs all of {', '.join(ARM_JOINTS)} in the model")


class ObservationMap:
    """The training observation vector from the benchmark's sensors (for policies and their teachers).

    task: "velocity" or "station"; tau: torque [N m] of a normalized action 1; arm_obs: the
    arm-obs ablation (servo targets instead of x_COM).
    """

    def __init__(self, task: str, tau: float, arm_obs: bool = False) -> None:
        self.task, self.tau, self.arm_obs = task, float(tau), bool(arm_obs)

    def reset(self, spec: TrialSpec, calib: Calibration) -> None:
        self.spec, self.calib = spec, calib
        self.arms = np.asarray(spec.arm_targets if spec.arm_targets is not None else np.zeros(len(ARM_JOINTS)))

    def __call__(self, obs: Observation) -> np.ndarray:
        R = mat_from_quat(obs.imu_quat) @ self.calib.R_imu_torso  # torso orientation in the world
        roll, pitch, yaw = euler_zyx(R)
        prev = np.asarray(obs.prev_action, float) / self.tau
        extra = self.arms if self.arm_obs else obs.com_B  # servos hold their targets
        ball = obs.p_iphone - R @ self.calib.iphone_offset
        return build_obs(
            self.task,
            obs.v_B,
            (roll, pitch),
            extra,
            obs.gyro,
            prev,
            command=obs.command,
            pos_err=ball[:2] - obs.goal[:2],
            yaw_err=wrap_angle(yaw - float(obs.goal[2])),
        )


class PolicyController:
    """A trained PPO policy behind the benchmark's Controller protocol (wheel torques in N m)."""

    def __init__(self, policy: LoadedPolicy, model: mujoco.MjModel | None = None) -> None:
        self.policy = policy
        self.task = policy.config["task"]
        self.tau = float(policy.config["torque_limit"])
        self.obs_map = ObservationMap(self.task, self.tau, bool(policy.config["env"].get("arm_obs", False)))
        self.name = f"ppo-{self.task}"

    def reset(self, spec: TrialSpec, calib: Calibration) -> None:
        if spec.task != self.task:
            raise PolicyError(f"policy trained for {self.task!r} cannot run a {spec.task!r} trial")
        self.obs_map.reset(spec, calib)

    def observation(self, obs: Observation) -> np.ndarray:
        """The training observation vector from the benchmark's sensors."""
        return self.obs_map(obs)

    def act(self, obs: Observation) -> np.ndarray:
        return self.policy.action(self.observation(obs)) * self.tau


@dataclass(frozen=True)
class PolicyFactory:
    """Picklable factory holding the loaded (numpy) policy; workers never touch torch."""

    path: str
    task: str
    policy: LoadedPolicy

    def __call__(self, m: mujoco.MjModel) -> PolicyController:
        check_model(self.policy.config, m, self.path)
        return PolicyController(self.policy, m)


def controller_factory(path: str | Path, task: str, model: mujoco.MjModel) -> PolicyFactory:
    """For ``ballbot eval --controller PATH``: load and check the policy once (one-line errors)."""
    return PolicyFactory(str(_resolve(path)), task, load_policy(path, task, model))
