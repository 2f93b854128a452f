"""Gymnasium environments for the paper's two PPO tasks (velocity tracking, station keeping).

MuJoCo-style envs (``frame_skip`` 5 at dt 0.002 s = 100 Hz control, ``reset_model``) on the
roller-level robot of :mod:`model_gen`. Training uses the robot *with* the virtual ball joint
(the paper's training stabilizer); the benchmark (``rl.benchmark.trials.run_trial``) evaluates the
same observation map on the robot without it. Everything is looked up by name.

Observations (the paper's Learning section, SI units, actions normalized):

* velocity tracking, 16: ``v_B`` (2, m/s) | command (vx, vy [m/s], wz [rad/s]) | roll, pitch
  (rad) | x_COM in the torso frame (3, m) | gyro (3, rad/s, + N(0, 0.009)) | a_{t-1} (3, in [-1, 1])
* station keeping, 17: ``v_B`` (2) | position error to the goal, world (2, m) | sin, cos of the
  yaw error | roll, pitch | x_COM (3) | gyro (3) | a_{t-1} (3). The paper's equation lists 14
  values for its 17 dims; the 3 missing ones are taken to be x_COM, as in velocity tracking.

Ablation ``arm_obs`` replaces x_COM by the 10 head/arm joint positions (23 / 24 dims).
"""

from __future__ import annotations

import copy
import math
from dataclasses import replace
from pathlib import Path
from typing import Any

import gymnasium as gym
import mujoco
import numpy as np
from gymnasium import spaces

from model_gen import names as N
from model_gen.index import RobotIndex, com_in_torso
from model_gen.names import FREE_ANG, FREE_QUAT, at
from model_gen.rotations import euler_zyx, mat_from_quat, quat_from_mat, rot_from_euler_zyx, wrap_angle
from model_gen.settle import Hold, settle_held
from rl.benchmark.trials import masked_command_update
from rl.control.linearize import match_passive_rates
from rl.envs.config import EnvConfig, EnvError
from rl.envs.observation import build_obs, obs_dim
from rl.envs.reward import reward_terms
from rl.randomization import apply_randomization, sample_randomization
from rl.tasks import COMMAND_RANGE, HORIZON, TILT_LIMIT

ENV_IDS = {"velocity": "Ballbot-VelocityTracking-v0", "station": "Ballbot-StationKeeping-v0"}


_DEFAULT_MODEL: dict[bool, str] = {}


def default_model_path(virtual_joint: bool = True) -> str:
    """A generated robot (no fit) in the temp dir, built once per process and variant."""
    if virtual_joint not in _DEFAULT_MODEL:
        import tempfile

        import model_gen

        out = Path(tempfile.gettempdir()) / "ballbot_rl_models" / f"robot_vj{int(virtual_joint)}.xml"
        if not out.exists():
            out.parent.mkdir(parents=True, exist_ok=True)
            tmp = out.with_suffix(f".{np.random.randint(1 << 30)}.xml")
            model_gen.generate(None, kind="robot", virtual_joint=virtual_joint, out=tmp, speed_seconds=0.0)
            tmp.replace(out)
        _DEFAULT_MODEL[virtual_joint] = str(out)
    return _DEFAULT_MODEL[virtual_joint]


class BallbotEnv(gym.Env):
    """The paper's velocity-tracking / station-keeping env (100 Hz, 3 normalized wheel torques)."""

    metadata = {"render_modes": []}

    def __init__(self, task: str = "velocity", config: EnvConfig | dict | None = None, **overrides: Any) -> None:
        cfg = EnvConfig.from_json(config) if isinstance(config, dict) else (config or EnvConfig(task=task))
        cfg = replace(cfg, task=task, **overrides).resolved()
        self.cfg = cfg
        self.task = task
        self.frame_skip = cfg.frame_skip
        path = cfg.model_path or default_model_path(True)
        self.model_nominal = mujoco.MjModel.from_xml_path(str(path))
        self.model = copy.deepcopy(self.model_nominal)
        self.data = mujoco.MjData(self.model)
        self.n = RobotIndex.from_model(self.model)
        if abs(self.model.opt.timestep * cfg.frame_skip - 0.01) > 1e-9:
            raise EnvError(f"timestep {self.model.opt.timestep} s x frame_skip {cfg.frame_skip} is not 0.01 s")
        wheels = list(self.n.wheel_actuators)
        limited = bool(np.all(self.model.actuator_ctrllimited[wheels]))
        motor = float(np.min(np.abs(self.model.actuator_ctrlrange[wheels]))) if limited else math.inf
        if cfg.torque_limit is not None and not 0 < cfg.torque_limit <= motor:
            raise EnvError(
                f"torque limit {cfg.torque_limit} N m must be in (0, {motor:g}] (the wheel motors' ctrlrange)"
            )
        if cfg.torque_limit is None and not limited:
            raise EnvError("the wheel motors have no ctrlrange: give a torque limit for action 1")
        self.tau_max = float(cfg.torque_limit if cfg.torque_limit is not None else motor)
        self.action_space = spaces.Box(-1.0, 1.0, shape=(3,), dtype=np.float32)
        dim = obs_dim(task, cfg.arm_obs)
        self.observation_space = spaces.Box(-np.inf, np.inf, shape=(dim,), dtype=np.float32)
        self._nominal_friction = (
            self.model_nominal.geom_friction.copy(),
            self.model_nominal.pair_friction.copy(),
            self.model_nominal.dof_frictionloss.copy(),
        )
        self._rng = np.random.default_rng()
        self.command = np.zeros(3)
        self.goal = np.zeros(3)
        self.prev_a = np.zeros(3)
        self.steps = 0
        self.randomization: dict[str, Any] = {}

    @property
    def dt(self) -> float:
        return self.model.opt.timestep * self.frame_skip

    # -- gymnasium API
    def reset(self, *, seed: int | None = None, options: dict | None = None):
        super().reset(seed=seed)
        if seed is not None:
            self._rng = np.random.default_rng(seed)
        obs = self.reset_model()
        return obs, {"command": self.command.copy(), "randomization": self.randomization}

    def step(self, action: np.ndarray):
        a = np.clip(np.asarray(action, dtype=float).reshape(N.N_WHEELS), -1.0, 1.0)
        m, d, n = self.model, self.data, self.n
        d.ctrl[list(n.wheel_actuators)] = a * self.tau_max
        mujoco.mj_step(m, d, nstep=self.frame_skip)
        self.steps += 1
        s = self._state(a)
        finite = bool(np.isfinite(d.qpos).all() and np.isfinite(d.qvel).all())
        healthy = finite and abs(s["roll"]) <= TILT_LIMIT and abs(s["pitch"]) <= TILT_LIMIT
        s["healthy"] = healthy
        terms = reward_terms(self.task, self.cfg, s)
        weighted = {k: self.cfg.weights[k] * v for k, v in terms.items()}
        reward = float(sum(weighted.values()))
        self.prev_a = a
        obs = self._obs(s) if finite else np.zeros(self.observation_space.shape, np.float32)
        info = {"reward_terms": weighted, "tilt": (s["roll"], s["pitch"])}
        truncated = healthy and self.steps >= self.cfg.horizon
        return obs, reward, not healthy, truncated, info

    # -- MuJoCo-style reset
    def reset_model(self) -> np.ndarray:
        """New episode: randomized friction, arms, command (masked update), pose and velocity."""
        rng, cfg, n = self._rng, self.cfg, self.n
        m = self.model
        m.geom_friction[:], m.pair_friction[:], m.dof_frictionloss[:] = self._nominal_friction
        self.randomization = sample_randomization(rng, cfg.friction)
        apply_randomization(m, n, self.randomization)
        arms = (
            np.array([rng.uniform(lo, hi) for lo, hi in n.arm_ranges]) if cfg.random_arms else np.zeros(len(n.arm_qadr))
        )
        if self.task == "velocity":
            self.command = masked_command_update(self.command, rng, COMMAND_RANGE)
            yaw, xy = rng.uniform(-math.pi, math.pi), np.zeros(2)
        else:
            self.command = np.zeros(3)
            yaw, xy = rng.uniform(-math.pi / 6, math.pi / 6), rng.uniform(-0.5, 0.5, size=2)
        tilt = math.radians(cfg.tilt_deg)
        roll, pitch = rng.uniform(-tilt, tilt, size=2) if tilt > 0 else (0.0, 0.0)
        v = rng.uniform(-0.5, 0.5, size=2)
        w = rng.uniform(-0.1, 0.1, size=3)
        self.data = reset_state(m, n, arms, xy, (roll, pitch, yaw), v, w, cfg.settle_steps)
        self.prev_a = np.zeros(3)
        self.steps = 0
        return self._obs(self._state(np.zeros(3)))

    # -- state and observation
    def _state(self, a: np.ndarray) -> dict[str, Any]:
        m, d, n = self.model, self.data, self.n
        R = d.xmat[n.torso].reshape(3, 3)
        roll, pitch, yaw = euler_zyx(R)
        w6 = np.zeros(6)
        mujoco.mj_objectVelocity(m, d, mujoco.mjtObj.mjOBJ_BODY, n.torso, w6, 1)
        return {
            "v_xy": n.sensor(d, N.SENSOR_B_VEL)[:2].copy(),
            "cmd": self.command,
            "w": w6[:3].copy(),
            "roll": roll,
            "pitch": pitch,
            "yaw": yaw,
            "pos_err": d.xpos[n.ball][:2] - self.goal[:2],
            "yaw_err": wrap_angle(yaw - self.goal[2]),
            "a": a,
            "a_prev": self.prev_a,
        }

    def _obs(self, s: dict[str, Any]) -> np.ndarray:
        m, d, n = self.model, self.data, self.n
        gyro = n.sensor(d, N.SENSOR_GYRO).copy()
        if self.cfg.gyro_noise > 0:
            gyro += self._rng.normal(0.0, self.cfg.gyro_noise, size=3)
        extra = d.qpos[list(n.arm_qadr)].copy() if self.cfg.arm_obs else com_in_torso(m, d, n)
        return build_obs(
            self.task,
            s["v_xy"],
            (s["roll"], s["pitch"]),
            extra,
            gyro,
            self.prev_a,
            command=self.command,
            pos_err=s["pos_err"],
            yaw_err=s["yaw_err"],
        )


def reset_state(
    m: mujoco.MjModel,
    n: RobotIndex,
    arms: np.ndarray,
    xy: np.ndarray,
    rpy: tuple[float, float, float],
    v: np.ndarray,
    w_body: np.ndarray,
    settle_steps: int = 150,
) -> mujoco.MjData:
    """MjData at the episode's initial state (either robot variant).

    Arms set to their targets and contacts settled with the torso held upright at the
    origin; then the torso is rotated about the ball centre to R = Rz(yaw) Ry(pitch) Rx(roll)
    and moved to xy; the ball rolls without slip at v (world, m/s), the torso turns at
    w_body (rad/s, body frame), wheel and roller rates are the least-squares rates that
    zero the wheel-ball contact velocities.
    """
    d = mujoco.MjData(m)
    mujoco.mj_resetData(m, d)
    ta = n.torso_qadr
    for qa, a, x in zip(n.arm_qadr, n.arm_actuators, arms):
        d.qpos[qa] = x
        d.ctrl[a] = x
    upright = np.array([1.0, 0.0, 0.0, 0.0])
    holds = [Hold(ta, d.qpos[ta : ta + 2].copy(), upright)]
    bq = None if n.virtual else n.ball_qadr
    if bq is not None:
        holds.append(Hold(bq, d.qpos[bq : bq + 2].copy(), upright))
    settle_held(m, d, settle_steps, holds, {n.torso_dadr + 2: 0.5, **{i: 0.5 for i in n.arm_dadr}})
    d.qvel[:] = 0.0
    mujoco.mj_forward(m, d)
    c = d.xpos[n.ball].copy()
    Rd = rot_from_euler_zyx(*rpy)
    dp = np.array([xy[0], xy[1], 0.0])
    pt = d.qpos[ta : ta + 3].copy()
    d.qpos[ta : ta + 3] = c + dp + Rd @ (pt - c)
    d.qpos[at(ta, FREE_QUAT)] = quat_from_mat(Rd @ mat_from_quat(d.qpos[at(ta, FREE_QUAT)]))
    if bq is not None:
        d.qpos[bq : bq + 3] = c + dp
    mujoco.mj_forward(m, d)
    # velocities
    r = n.ball_radius
    vw = np.array([v[0], v[1], 0.0])
    wb = np.cross([0.0, 0.0, 1.0], vw) / r  # ball angular velocity, world
    Rt = d.xmat[n.torso].reshape(3, 3)
    Rb = d.xmat[n.ball].reshape(3, 3)
    wt = Rt @ np.asarray(w_body, float)
    c = d.xpos[n.ball]
    td = n.torso_dadr
    d.qvel[td : td + 3] = vw + np.cross(wt, d.xpos[n.torso] - c)
    d.qvel[at(td, FREE_ANG)] = np.asarray(w_body, float)
    bd = int(m.jnt_dofadr[n.ball_joint])
    if n.virtual:
        d.qvel[bd : bd + 3] = Rb.T @ (wb - wt)  # ball joint: relative angular velocity in the ball frame
    else:
        d.qvel[bd : bd + 3] = vw
        d.qvel[at(bd, FREE_ANG)] = Rb.T @ wb
    _match_wheel_rates(m, d, n)
    mujoco.mj_forward(m, d)
    return d


def _match_wheel_rates(m: mujoco.MjModel, d: mujoco.MjData, n: RobotIndex) -> None:
    """Least-squares wheel/roller rates that zero the relative velocity at every wheel-ball contact."""
    d.qvel[:] = match_passive_rates(m, d, n.ball, n.ball_geoms, n.passive_dofs, d.qvel)


def register_envs() -> None:
    """Register the two env ids with gymnasium (idempotent); horizons via max_episode_steps."""
    for task, env_id in ENV_IDS.items():
        if env_id not in gym.registry:
            gym.register(
                id=env_id, entry_point="rl.envs.env:BallbotEnv", kwargs={"task": task}, max_episode_steps=HORIZON[task]
            )


register_envs()
