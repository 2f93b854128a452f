"""Gymnasium environments for the paper's two PPO tasks (velocity tracking, station keeping).

MuJoCo-style envs (``frame_skip`` 5 at dt 0.002 s = 100 Hz control, ``reset_model``) on the
roller-level robot of :mod:`model_gen`. Training uses the robot *with* the virtual ball joint
(the paper's training stabilizer); the benchmark (``rl.scenarios.run_trial``) evaluates the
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
from dataclasses import asdict, dataclass, field, replace
from pathlib import Path
from types import SimpleNamespace
from typing import Any

import gymnasium as gym
import mujoco
import numpy as np
from gymnasium import spaces

from sysid.errors import BallbotError

from .linearize import ARM_JOINTS, euler_zyx, match_passive_rates, mat_from_quat, quat_from_mat, rot_from_euler_zyx, wrap_angle
from .scenarios import (COMMAND_RANGE, GYRO_NOISE_STD, HORIZON, TASKS, TILT_LIMIT, masked_command_update,
                        set_ball_floor_friction)

ENV_IDS = {"velocity": "Ballbot-VelocityTracking-v0", "station": "Ballbot-StationKeeping-v0"}
OBS_DIM = {"velocity": 16, "station": 17}
N_ARM_OBS = len(ARM_JOINTS)  # 10 head/arm joints replace x_COM (3) in the arm-obs ablation
FRAME_SKIP = 5
PHYSICS_DT = 0.002  # s

# The paper's Table tab:Learning_Reward: term -> weight (one place; the env multiplies and logs each term).
REWARD_WEIGHTS: dict[str, dict[str, float]] = {
    "velocity": {"lin_vel": 0.5, "yaw_vel": 0.5, "ang_vel": -0.1, "torque": -0.1, "action_rate": -0.1,
                 "alive": 1.0},
    "station": {"pos_heading": 1.0, "ang_vel": -0.001, "tilt": -0.001, "torque": -0.01, "action_rate": -0.01,
                "alive": 1.0},
}


class EnvError(BallbotError):
    """A training environment cannot be built as asked."""


@dataclass(frozen=True)
class FrictionRanges:
    """Training domain randomization ranges (uniform); None switches a channel off.

    floor_slide: ball-floor tangential friction coefficient; wheel_coulomb: wheel joint
    frictionloss [N m], drawn per wheel; torsion: ball-floor torsional friction [m].
    source: where the ranges come from ("paper" or a fit report description).
    """

    floor_slide: tuple[float, float] | None = (0.6, 1.2)
    wheel_coulomb: tuple[float, float] | None = (0.08, 0.12)
    torsion: tuple[float, float] | None = None
    source: str = "paper"


@dataclass(frozen=True)
class EnvConfig:
    """Everything that defines a training environment (JSON-able; ablations are switches here).

    kernel: tracking reward shape, "exp" = exp(-e^2/sigma^2) or "tanh" = 1 - tanh(|e|/sigma);
    defaults are the paper's (velocity: exp, sigma 0.07; station: tanh, sigma 1).
    torque_limit: |wheel torque| for action 1 [N m]; None = the motor ctrlrange.
    """

    task: str = "velocity"
    model_path: str | None = None  # robot MJCF (with the virtual ball joint for training); None = generated
    frame_skip: int = FRAME_SKIP
    horizon: int | None = None  # control steps; None = the paper's (1000 / 2000)
    weights: dict[str, float] | None = None  # None = REWARD_WEIGHTS[task]
    kernel: str | None = None
    sigma: float | None = None  # lin_vel (velocity) or pos_heading (station) kernel width
    sigma_w: float | None = None  # yaw_vel kernel width [rad/s] (velocity)
    arm_obs: bool = False
    gyro_noise: float = GYRO_NOISE_STD  # rad/s; 0 = the w/o-imu-noise ablation
    friction: FrictionRanges | None = field(default_factory=FrictionRanges)  # None = w/o friction randomization
    random_arms: bool = True
    tilt_deg: float = 5.0  # roll and pitch U(-x, x) at reset
    torque_limit: float | None = None
    settle_steps: int = 150  # physics steps to settle contacts and arms at reset (torso held)

    def resolved(self) -> "EnvConfig":
        if self.task not in TASKS:
            raise EnvError(f"unknown task {self.task!r} (choose from {', '.join(TASKS)})")
        vel = self.task == "velocity"
        return replace(self, horizon=self.horizon or HORIZON[self.task],
                       weights=dict(self.weights or REWARD_WEIGHTS[self.task]),
                       kernel=self.kernel or ("exp" if vel else "tanh"),
                       sigma=self.sigma if self.sigma is not None else (0.07 if vel else 1.0),
                       sigma_w=self.sigma_w if self.sigma_w is not None else 0.07)

    def to_json(self) -> dict[str, Any]:
        return asdict(self.resolved())

    @classmethod
    def from_json(cls, d: dict[str, Any]) -> "EnvConfig":
        d = dict(d)
        fr = d.get("friction")
        if isinstance(fr, dict):
            d["friction"] = FrictionRanges(**{k: (tuple(v) if isinstance(v, list) else v) for k, v in fr.items()})
        return cls(**d)


def obs_dim(task: str, arm_obs: bool = False) -> int:
    return OBS_DIM[task] + (N_ARM_OBS - 3 if arm_obs else 0)


# --------------------------------------------------------------------------- reward kernels
def kernel_value(err_sq: float, sigma: float, kind: str) -> float:
    """Tracking kernel on a squared error: exp(-e^2/s^2) or 1 - tanh(|e|/s)."""
    if kind == "exp":
        return math.exp(-err_sq / sigma**2)
    if kind == "tanh":
        return 1.0 - math.tanh(math.sqrt(err_sq) / sigma)
    raise EnvError(f"unknown reward kernel {kind!r} (exp or tanh)")


def reward_terms(task: str, cfg: EnvConfig, s: dict[str, Any]) -> dict[str, float]:
    """Unweighted reward terms of tab:Learning_Reward from the state summary ``s``.

    s: v_xy (body, m/s), cmd (3), w (3, body rad/s, true), roll, pitch, pos_err (2, m),
    yaw_err (rad), a, a_prev (normalized actions), healthy (bool).
    """
    c = cfg.resolved()
    a, ap = np.asarray(s["a"], float), np.asarray(s["a_prev"], float)
    w = np.asarray(s["w"], float)
    out = {"torque": float(a @ a), "action_rate": float((a - ap) @ (a - ap)), "alive": float(bool(s["healthy"]))}
    if task == "velocity":
        cmd = np.asarray(s["cmd"], float)
        ev = np.asarray(s["v_xy"], float) - cmd[:2]
        out["lin_vel"] = kernel_value(float(ev @ ev), c.sigma, c.kernel)
        out["yaw_vel"] = kernel_value(float((w[2] - cmd[2]) ** 2), c.sigma_w, c.kernel)
        out["ang_vel"] = float(w[0] ** 2 + w[1] ** 2)
    else:
        e = np.array([*np.asarray(s["pos_err"], float), float(s["yaw_err"])])
        out["pos_heading"] = kernel_value(float(e @ e), c.sigma, c.kernel)
        out["ang_vel"] = float(w @ w)
        out["tilt"] = float(s["roll"] ** 2 + s["pitch"] ** 2)
    return out


# --------------------------------------------------------------------------- observation map (shared with rl.policy)
def build_obs(task: str, v_B: np.ndarray, tilt: tuple[float, float], com_or_arms: np.ndarray, gyro: np.ndarray,
              prev_a: np.ndarray, command: np.ndarray | None = None, pos_err: np.ndarray | None = None,
              yaw_err: float = 0.0) -> np.ndarray:
    """The paper's observation vector (float32); the same function serves training and the benchmark."""
    if task == "velocity":
        parts = [v_B[:2], command, tilt, com_or_arms, gyro, prev_a]
    else:
        parts = [v_B[:2], pos_err, [math.sin(yaw_err), math.cos(yaw_err)], tilt, com_or_arms, gyro, prev_a]
    return np.concatenate([np.asarray(p, dtype=np.float64).ravel() for p in parts]).astype(np.float32)


# --------------------------------------------------------------------------- model access by name
@dataclass
class Names:
    """Addresses for either robot variant (free ball, or ball on the virtual joint)."""

    torso: int
    ball: int
    torso_qadr: int
    torso_dadr: int
    ball_joint: int  # virtual_ball_joint or ball_free
    virtual: bool
    ball_geoms: tuple[int, ...]
    ball_radius: float
    wheel_dofs: tuple[int, ...]
    wheel_actuators: tuple[int, ...]
    passive_dofs: tuple[int, ...]
    arm_qadr: tuple[int, ...]
    arm_dadr: tuple[int, ...]
    arm_actuators: tuple[int, ...]
    arm_ranges: np.ndarray
    sensors: dict[str, tuple[int, int]]

    @classmethod
    def from_model(cls, m: mujoco.MjModel) -> "Names":
        J, B, A, SE = mujoco.mjtObj.mjOBJ_JOINT, mujoco.mjtObj.mjOBJ_BODY, mujoco.mjtObj.mjOBJ_ACTUATOR, mujoco.mjtObj.mjOBJ_SENSOR
        missing = []

        def need(t, name):
            i = mujoco.mj_name2id(m, t, name)
            if i < 0:
                missing.append(name)
            return i

        torso, ball, jt = need(B, "torso"), need(B, "ball"), need(J, "torso_free")
        jv = mujoco.mj_name2id(m, J, "virtual_ball_joint")
        jb = jv if jv >= 0 else need(J, "ball_free")
        wj = [need(J, f"wheel_{w}") for w in range(3)]
        wa = [need(A, f"wheel_{w}_motor") for w in range(3)]
        sensors = {}
        for name in ("imu_gyro", "imu_quat", "B_vel"):
            i = need(SE, name)
            if i >= 0:
                sensors[name] = (int(m.sensor_adr[i]), int(m.sensor_dim[i]))
        if missing:
            raise EnvError("model lacks " + ", ".join(missing) + " (see the model_gen name contract)")
        passive = [int(m.jnt_dofadr[j]) for j in wj]
        for j in range(m.njnt):
            n = mujoco.mj_id2name(m, J, j) or ""
            if n.startswith("roller_") and m.jnt_type[j] == mujoco.mjtJoint.mjJNT_HINGE:
                passive.append(int(m.jnt_dofadr[j]))
        aq, ad, aa, ar = [], [], [], []
        for n in ARM_JOINTS:
            j, a = mujoco.mj_name2id(m, J, n), mujoco.mj_name2id(m, A, f"{n}_servo")
            if j >= 0 and a >= 0:
                aq.append(int(m.jnt_qposadr[j]))
                ad.append(int(m.jnt_dofadr[j]))
                aa.append(a)
                ar.append(m.actuator_ctrlrange[a] if m.actuator_ctrllimited[a] else
                          (m.jnt_range[j] if m.jnt_limited[j] else [-math.pi / 2, math.pi / 2]))
        bg = tuple(g for g in range(m.ngeom) if m.geom_bodyid[g] == ball)
        sph = [g for g in bg if m.geom_type[g] == mujoco.mjtGeom.mjGEOM_SPHERE]
        return cls(torso=torso, ball=ball, torso_qadr=int(m.jnt_qposadr[jt]), torso_dadr=int(m.jnt_dofadr[jt]),
                   ball_joint=jb, virtual=jv >= 0, ball_geoms=bg, ball_radius=float(m.geom_size[sph[0], 0]),
                   wheel_dofs=tuple(int(m.jnt_dofadr[j]) for j in wj), wheel_actuators=tuple(wa),
                   passive_dofs=tuple(passive), arm_qadr=tuple(aq), arm_dadr=tuple(ad), arm_actuators=tuple(aa),
                   arm_ranges=np.asarray(ar, float).reshape(-1, 2), sensors=sensors)

    def sensor(self, d: mujoco.MjData, name: str) -> np.ndarray:
        adr, dim = self.sensors[name]
        return d.sensordata[adr:adr + dim]


def com_in_torso(m: mujoco.MjModel, d: mujoco.MjData, n: Names) -> np.ndarray:
    """x_COM: CoM of the robot without the ball minus the ball centre, torso frame [m] (both variants)."""
    mt = m.body_subtreemass[n.torso]
    com = d.subtree_com[n.torso] * mt
    if n.virtual:  # the ball is inside the torso subtree: take it out
        mb = m.body_subtreemass[n.ball]
        com = (com - d.subtree_com[n.ball] * mb) / (mt - mb)
    else:
        com = com / mt
    return d.xmat[n.torso].reshape(3, 3).T @ (com - d.xpos[n.ball])


# --------------------------------------------------------------------------- domain randomization
def sample_randomization(m: mujoco.MjModel, rng: np.random.Generator, fr: FrictionRanges | None) -> dict[str, Any]:
    """Draw the friction values of one episode (floor slide, per-wheel Coulomb [N m], torsion [m])."""
    if fr is None:
        return {}
    out: dict[str, Any] = {}
    if fr.floor_slide:
        out["floor_slide"] = float(rng.uniform(*fr.floor_slide))
    if fr.wheel_coulomb:
        out["wheel_coulomb"] = rng.uniform(*fr.wheel_coulomb, size=3).tolist()
    if fr.torsion:
        out["torsion"] = float(rng.uniform(*fr.torsion))
    return out


def apply_randomization(m: mujoco.MjModel, n: Names, values: dict[str, Any]) -> None:
    """Write sampled friction values into ``m`` in place."""
    set_ball_floor_friction(m, SimpleNamespace(ball_geoms=n.ball_geoms), slide=values.get("floor_slide"),
                            torsion=values.get("torsion"))
    if "wheel_coulomb" in values:
        m.dof_frictionloss[list(n.wheel_dofs)] = values["wheel_coulomb"]


def domain_randomize(m: mujoco.MjModel, rng: np.random.Generator,
                     fr: FrictionRanges | None = FrictionRanges()) -> mujoco.MjModel:
    """Pure function of (model, rng, ranges): a randomized copy of ``m`` (either robot variant)."""
    out = copy.deepcopy(m)
    apply_randomization(out, Names.from_model(out), sample_randomization(out, rng, fr))
    return out


def friction_from_fit(report_path: str | Path, floor_frac: float = 0.2) -> FrictionRanges:
    """Wheel Coulomb range from a fit report: the Dc ci95, widened to at least +-floor_frac*Dc.

    The synthetic and bench fits give ci95 of a few 1e-6 N m, which would switch the
    randomization off; the floor (paper: 0.08-0.12 around 0.1, i.e. +-20 %) keeps it, and
    ``source`` says which of the two set the range.
    """
    from sysid.report import read_report

    r = read_report(report_path)
    dc = r["params"]["Dc"]
    v = float(dc["value"])
    ci = dc.get("ci95")
    half_ci = (float(ci[1]) - float(ci[0])) / 2 if ci else 0.0
    half = max(half_ci, floor_frac * abs(v))
    which = "ci95" if half_ci >= floor_frac * abs(v) else f"ci95 (+-{half_ci:.2g} N m) widened to +-{floor_frac:.0%} of Dc"
    return FrictionRanges(wheel_coulomb=(max(0.0, v - half), v + half),
                          source=f"fit report {Path(report_path).name} sha256 {r['sha256'][:16]}: Dc {v:.4g} N m, {which}")


# --------------------------------------------------------------------------- environment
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
        self.n = Names.from_model(self.model)
        if abs(self.model.opt.timestep * cfg.frame_skip - 0.01) > 1e-9:
            raise EnvError(f"timestep {self.model.opt.timestep} s x frame_skip {cfg.frame_skip} is not 0.01 s")
        wheels = list(self.n.wheel_actuators)
        limited = bool(np.all(self.model.actuator_ctrllimited[wheels]))
        motor = float(np.min(np.abs(self.model.actuator_ctrlrange[wheels]))) if limited else math.inf
        if cfg.torque_limit is not None and not 0 < cfg.torque_limit <= motor:
            raise EnvError(f"torque limit {cfg.torque_limit} N m must be in (0, {motor:g}] (the wheel motors' ctrlrange)")
        if cfg.torque_limit is None and not limited:
            raise EnvError("the wheel motors have no ctrlrange: give a torque limit for action 1")
        self.tau_max = float(cfg.torque_limit if cfg.torque_limit is not None else motor)
        self.action_space = spaces.Box(-1.0, 1.0, shape=(3,), dtype=np.float32)
        dim = obs_dim(task, cfg.arm_obs)
        self.observation_space = spaces.Box(-np.inf, np.inf, shape=(dim,), dtype=np.float32)
        self._nominal_friction = (self.model_nominal.geom_friction.copy(), self.model_nominal.pair_friction.copy(),
                                  self.model_nominal.dof_frictionloss.copy())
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
        a = np.clip(np.asarray(action, dtype=float).reshape(3), -1.0, 1.0)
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
        self.randomization = sample_randomization(m, rng, cfg.friction)
        apply_randomization(m, n, self.randomization)
        arms = (np.array([rng.uniform(lo, hi) for lo, hi in n.arm_ranges]) if cfg.random_arms
                else np.zeros(len(n.arm_qadr)))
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
        return {"v_xy": n.sensor(d, "B_vel")[:2].copy(), "cmd": self.command, "w": w6[:3].copy(), "roll": roll,
                "pitch": pitch, "yaw": yaw, "pos_err": d.xpos[n.ball][:2] - self.goal[:2],
                "yaw_err": wrap_angle(yaw - self.goal[2]), "a": a, "a_prev": self.prev_a}

    def _obs(self, s: dict[str, Any]) -> np.ndarray:
        m, d, n = self.model, self.data, self.n
        gyro = n.sensor(d, "imu_gyro").copy()
        if self.cfg.gyro_noise > 0:
            gyro += self._rng.normal(0.0, self.cfg.gyro_noise, size=3)
        extra = d.qpos[list(n.arm_qadr)].copy() if self.cfg.arm_obs else com_in_torso(m, d, n)
        return build_obs(self.task, s["v_xy"], (s["roll"], s["pitch"]), extra, gyro, self.prev_a,
                         command=self.command, pos_err=s["pos_err"], yaw_err=s["yaw_err"])


def reset_state(m: mujoco.MjModel, n: Names, arms: np.ndarray, xy: np.ndarray, rpy: tuple[float, float, float],
                v: np.ndarray, w_body: np.ndarray, settle_steps: int = 150) -> mujoco.MjData:
    """MjData at the episode's initial state (either robot variant).

    Arms set to their targets and contacts settled with the torso held upright at the
    origin; then the torso is rotated about the ball centre to R = Rz(yaw) Ry(pitch) Rx(roll)
    and moved to xy; the ball rolls without slip at v (world, m/s), the torso turns at
    w_body (rad/s, body frame), wheel and roller rates are the least-squares rates that
    zero the wheel-ball contact velocities.
    """
    d = mujoco.MjData(m)
    mujoco.mj_resetData(m, d)
    ta, tq = n.torso_qadr, n.torso_qadr + 3
    for qa, a, x in zip(n.arm_qadr, n.arm_actuators, arms):
        d.qpos[qa] = x
        d.ctrl[a] = x
    p0 = d.qpos[ta:ta + 3].copy()
    bq = None if n.virtual else int(m.jnt_qposadr[n.ball_joint])
    b0 = None if n.virtual else d.qpos[bq:bq + 3].copy()
    arm_d = list(n.arm_dadr)
    for _ in range(settle_steps):
        mujoco.mj_step(m, d)
        keep = d.qvel[arm_d].copy()
        vz = d.qvel[n.torso_dadr + 2]
        d.qpos[ta:ta + 2] = p0[:2]
        d.qpos[tq:tq + 4] = (1, 0, 0, 0)
        d.qvel[:] = 0.0
        d.qvel[n.torso_dadr + 2] = 0.5 * vz
        d.qvel[arm_d] = 0.5 * keep
        if bq is not None:
            bd = int(m.jnt_dofadr[n.ball_joint])
            d.qpos[bq:bq + 2] = b0[:2]
            d.qpos[bq + 3:bq + 7] = (1, 0, 0, 0)
    d.qvel[:] = 0.0
    mujoco.mj_forward(m, d)
    c = d.xpos[n.ball].copy()
    Rd = rot_from_euler_zyx(*rpy)
    dp = np.array([xy[0], xy[1], 0.0])
    pt = d.qpos[ta:ta + 3].copy()
    d.qpos[ta:ta + 3] = c + dp + Rd @ (pt - c)
    d.qpos[tq:tq + 4] = quat_from_mat(Rd @ mat_from_quat(d.qpos[tq:tq + 4]))
    if bq is not None:
        d.qpos[bq:bq + 3] = c + dp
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
    d.qvel[td:td + 3] = vw + np.cross(wt, d.xpos[n.torso] - c)
    d.qvel[td + 3:td + 6] = np.asarray(w_body, float)
    bd = int(m.jnt_dofadr[n.ball_joint])
    if n.virtual:
        d.qvel[bd:bd + 3] = Rb.T @ (wb - wt)  # ball joint: relative angular velocity in the ball frame
    else:
        d.qvel[bd:bd + 3] = vw
        d.qvel[bd + 3:bd + 6] = Rb.T @ wb
    _match_wheel_rates(m, d, n)
    mujoco.mj_forward(m, d)
    return d


def _match_wheel_rates(m: mujoco.MjModel, d: mujoco.MjData, n: Names) -> None:
    """Least-squares wheel/roller rates that zero the relative velocity at every wheel-ball contact."""
    d.qvel[:] = match_passive_rates(m, d, n.ball, n.ball_geoms, n.passive_dofs, d.qvel)


def register_envs() -> None:
    """Register the two env ids with gymnasium (idempotent); horizons via max_episode_steps."""
    for task, env_id in ENV_IDS.items():
        if env_id not in gym.registry:
            gym.register(id=env_id, entry_point="rl.envs:BallbotEnv", kwargs={"task": task},
                         max_episode_steps=HORIZON[task])


register_envs()
