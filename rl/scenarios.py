"""The paper's benchmark protocol: tasks, difficulty levels, resets, commands, one trial.

Shared by the LQR baseline and the RL policy (issue 7).  Everything random is drawn
from numpy Generators derived from one seed, so a (task, level, trials, seed) tuple
fixes every trial exactly, whichever process runs it.

Units: SI (m, s, rad, N m) everywhere; metrics convert to cm/s and 1e-2 rad/s.
"""

from __future__ import annotations

import copy
import math
from dataclasses import asdict, dataclass, field
from typing import Protocol, runtime_checkable

import mujoco
import numpy as np

from sysid.errors import BallbotError

from .linearize import (RobotIndex, euler_zyx, lift_velocity, mat_from_quat, rot_from_euler_zyx, upright_data,
                        _set_rigid_pose)

TASKS = ("velocity", "station")
LEVELS = (1, 2, 3, 4)
CONTROL_DT = 0.01  # s (100 Hz, frame_skip 5 at dt 0.002)
HORIZON = {"velocity": 1000, "station": 2000}  # control steps
TILT_LIMIT = math.radians(20.0)  # rad, roll or pitch beyond this ends a trial as a failure
COMMAND_RANGE = (-0.5, 0.5)  # V_min, V_max for vx [m/s], vy [m/s], wz [rad/s]
GYRO_NOISE_STD = 0.009  # rad/s, N(0, 0.009) per axis, every step
VELOCITY_RESETS = ("rolling", "torso", "rest")
"""How the initial velocities enter the state (``TrialSpec.velocity_reset``):

- ``rolling`` (this benchmark's default, the paper's training reset): v ~ U(-0.5, 0.5) m/s per
  axis and w ~ U(-0.1, 0.1) rad/s; the ball rolls without slip at v, the torso moves with it and
  turns at w about the ball centre, wheel and roller rates match the wheel-ball contacts;
- ``torso`` (the public implementation's reset, which sets only the floating base's qvel): the
  same v and w on the torso alone (v at the ball centre); ball, wheels and rollers start at
  rest, so the contacts share the momentum in the first steps;
- ``rest``: v = 0 and w = 0, the robot starts at rest (only the command is a step). The paper's
  evaluation list perturbs the initial state only at level 3 (tilt) and does not say whether its
  trials keep the training reset's velocities; this is the other reading.
Every mode draws the same random numbers, so the trials differ only in their initial velocities.
"""
LEVEL_NAMES = {
    1: "Fixed home position P0",
    2: "Fixed P0 & random friction",
    3: "Fixed P0 & random orientation",
    4: "Random arm pose",
}


class ScenarioError(BallbotError):
    """A bad task/level/trial request."""


@dataclass(frozen=True)
class Level:
    """One difficulty level: which assumptions of the nominal model it breaks."""

    number: int
    name: str
    random_arms: bool = False
    torsion_range: tuple[float, float] | None = None  # ball-floor torsional friction, U(lo, hi)
    tilt_range_deg: float = 0.0  # roll and pitch each U(-x, x) deg at reset


LEVEL_SPECS = {
    1: Level(1, LEVEL_NAMES[1]),
    2: Level(2, LEVEL_NAMES[2], torsion_range=(0.01, 0.5)),
    3: Level(3, LEVEL_NAMES[3], tilt_range_deg=5.0),
    4: Level(4, LEVEL_NAMES[4], random_arms=True),
}


@dataclass(frozen=True)
class TrialSpec:
    """Everything that defines one trial (picklable, JSON-able)."""

    task: str
    level: int
    trial: int
    seed: int
    command: tuple[float, float, float]  # body-frame (vx [m/s], vy [m/s], wz [rad/s]); zeros for station
    goal: tuple[float, float, float]  # world (x [m], y [m], yaw [rad]) for station keeping
    yaw: float  # rad
    roll: float  # rad
    pitch: float  # rad
    xy: tuple[float, float]  # m, initial ball position
    v: tuple[float, float]  # m/s, initial horizontal velocity (world)
    w: tuple[float, float, float]  # rad/s, initial torso angular velocity (body frame)
    arm_targets: tuple[float, ...] | None  # servo targets [rad] by RobotIndex.arm_actuators order
    torsion: float | None  # ball-floor torsional friction [m], None = model value
    gyro_noise: float = GYRO_NOISE_STD
    horizon: int = 0
    velocity_reset: str = "rolling"  # one of VELOCITY_RESETS: how v and w enter the initial state

    def to_json(self) -> dict:
        return asdict(self)


def masked_command_update(x: np.ndarray, rng: np.random.Generator,
                          vrange: tuple[float, float] = COMMAND_RANGE) -> np.ndarray:
    """The paper's rule x_{k+1} = x_k - w (.) (x_k - z (.) y), y ~ U(Vmin, Vmax)^3, z, w ~ Bernoulli(0.5)^3."""
    y = rng.uniform(vrange[0], vrange[1], size=3)
    z = rng.random(3) < 0.5
    w = rng.random(3) < 0.5
    return x - w * (x - z * y)


def command_sequence(n: int, rng: np.random.Generator, vrange: tuple[float, float] = COMMAND_RANGE) -> np.ndarray:
    """Episode commands for n consecutive trials: x_0 = 0, one masked update per reset."""
    x = np.zeros(3)
    out = np.zeros((n, 3))
    for k in range(n):
        x = masked_command_update(x, rng, vrange)
        out[k] = x
    return out


def arm_ranges(m: mujoco.MjModel, idx: RobotIndex) -> np.ndarray:
    """(n_arm, 2) control ranges [rad] of the head/arm servos (joint range if the servo is unlimited)."""
    out = []
    for j, a in zip(idx.arm_joints, idx.arm_actuators):
        if m.actuator_ctrllimited[a]:
            out.append(m.actuator_ctrlrange[a])
        elif m.jnt_limited[j]:
            out.append(m.jnt_range[j])
        else:
            out.append([-math.pi / 2, math.pi / 2])
    return np.asarray(out, dtype=float).reshape(-1, 2)


def make_trials(task: str, level: int, n: int, seed: int, m: mujoco.MjModel | None = None,
                velocity_reset: str = "rolling") -> list[TrialSpec]:
    """The n trials of (task, level) for ``seed``; ``m`` is needed for level 4 (arm ranges).

    ``velocity_reset`` (one of VELOCITY_RESETS) changes only how the same sampled v and w
    enter the initial state, so every mode shares every random draw."""
    if velocity_reset not in VELOCITY_RESETS:
        raise ScenarioError(f"unknown velocity reset {velocity_reset!r} (choose from {', '.join(VELOCITY_RESETS)})")
    if task not in TASKS:
        raise ScenarioError(f"unknown task {task!r} (choose from {', '.join(TASKS)})")
    if level not in LEVEL_SPECS:
        raise ScenarioError(f"unknown level {level!r} (choose from 1, 2, 3, 4)")
    if n < 1:
        raise ScenarioError(f"--trials must be at least 1 (got {n})")
    lv = LEVEL_SPECS[level]
    root = np.random.SeedSequence([int(seed), TASKS.index(task), level])
    cmd_rng, *trial_seqs = [np.random.default_rng(s) for s in root.spawn(n + 1)]
    commands = command_sequence(n, cmd_rng) if task == "velocity" else np.zeros((n, 3))
    ranges = None
    if lv.random_arms:
        if m is None:
            raise ScenarioError("level 4 needs the model to sample arm configurations")
        ranges = arm_ranges(m, RobotIndex.from_model(m))
    trials = []
    for k, rng in enumerate(trial_seqs):
        if task == "velocity":
            yaw = rng.uniform(-math.pi, math.pi)
            xy = (0.0, 0.0)
        else:
            yaw = rng.uniform(-math.pi / 6, math.pi / 6)
            xy = tuple(float(a) for a in rng.uniform(-0.5, 0.5, size=2))
        tilt = np.radians(lv.tilt_range_deg)
        roll, pitch = (rng.uniform(-tilt, tilt, size=2) if lv.tilt_range_deg > 0 else (0.0, 0.0))
        v = tuple(float(a) for a in rng.uniform(-0.5, 0.5, size=2))
        w = tuple(float(a) for a in rng.uniform(-0.1, 0.1, size=3))
        if velocity_reset == "rest":
            v, w = (0.0, 0.0), (0.0, 0.0, 0.0)
        arms = tuple(float(rng.uniform(lo, hi)) for lo, hi in ranges) if ranges is not None else None
        torsion = float(rng.uniform(*lv.torsion_range)) if lv.torsion_range else None
        trials.append(TrialSpec(task=task, level=level, trial=k, seed=int(rng.integers(2**31 - 1)),
                                command=tuple(float(c) for c in commands[k]), goal=(0.0, 0.0, 0.0),
                                yaw=float(yaw), roll=float(roll), pitch=float(pitch), xy=xy, v=v, w=w,
                                arm_targets=arms, torsion=torsion, horizon=HORIZON[task],
                                velocity_reset=velocity_reset))
    return trials


# --------------------------------------------------------------------------- model edits
def ball_floor_geoms(m: mujoco.MjModel, idx: RobotIndex) -> tuple[list[int], list[int]]:
    """(explicit contact pairs, floor geoms) through which the ball touches the world body."""
    bg = set(idx.ball_geoms)
    pairs = [p for p in range(m.npair)
             if (m.pair_geom1[p] in bg and m.geom_bodyid[m.pair_geom2[p]] == 0)
             or (m.pair_geom2[p] in bg and m.geom_bodyid[m.pair_geom1[p]] == 0)]
    floor = [g for g in range(m.ngeom) if m.geom_bodyid[g] == 0 and m.geom_contype[g] | m.geom_conaffinity[g]]
    return pairs, floor


def set_ball_floor_friction(m: mujoco.MjModel, idx: RobotIndex, slide: float | None = None,
                            torsion: float | None = None) -> None:
    """Set the ball-floor sliding / torsional friction in place.

    With explicit pairs their friction is set; otherwise the ball and floor geoms get the
    value (MuJoCo mixes geom friction by maximum, so the contact then has exactly this
    value; torsion only acts in condim >= 4 contacts, i.e. ball-floor).
    """
    pairs, floor = ball_floor_geoms(m, idx)
    if pairs:
        for p in pairs:
            if slide is not None:
                m.pair_friction[p, 0:2] = slide
            if torsion is not None:
                m.pair_friction[p, 2] = torsion
        return
    for g in (*idx.ball_geoms, *floor):
        if slide is not None:
            m.geom_friction[g, 0] = slide
        if torsion is not None:
            m.geom_friction[g, 1] = torsion


@dataclass(frozen=True)
class DomainRandomization:
    """Ranges for :func:`domain_randomize` (the paper's, hand-set; issue 7 may pass fitted ones)."""

    floor_slide: tuple[float, float] | None = (0.6, 1.2)  # ball-floor tangential friction, U
    wheel_coulomb: tuple[float, float] | None = (0.08, 0.12)  # wheel frictionloss [N m], U per wheel
    torsion: tuple[float, float] | None = None  # ball-floor torsional friction [m], U
    source: str = "paper"


def domain_randomize(m: mujoco.MjModel, rng: np.random.Generator,
                     dr: DomainRandomization = DomainRandomization()) -> mujoco.MjModel:
    """Return a randomized copy of ``m`` (``m`` is untouched): a pure function of (model, rng, ranges)."""
    out = copy.deepcopy(m)
    idx = RobotIndex.from_model(out)
    slide = float(rng.uniform(*dr.floor_slide)) if dr.floor_slide else None
    torsion = float(rng.uniform(*dr.torsion)) if dr.torsion else None
    set_ball_floor_friction(out, idx, slide=slide, torsion=torsion)
    if dr.wheel_coulomb:
        out.dof_frictionloss[list(idx.wheel_dofs)] = rng.uniform(*dr.wheel_coulomb, size=len(idx.wheel_dofs))
    return out


def trial_model(m: mujoco.MjModel, spec: TrialSpec) -> mujoco.MjModel:
    """Copy of ``m`` with the level's model changes for this trial (level 2: torsional friction)."""
    out = copy.deepcopy(m)
    if spec.torsion is not None:
        set_ball_floor_friction(out, RobotIndex.from_model(out), torsion=spec.torsion)
    return out


# --------------------------------------------------------------------------- controller interface
@dataclass
class Observation:
    """What a controller may see at one control step (sensors as named in model_gen, noise added).

    gyro [rad/s] (imu frame, with N(0, gyro_noise) per axis), imu_quat (w, x, y, z, world
    from imu frame), v_B [m/s] (velocimeter in frame B), p_iphone [m] (world), com_B [m]
    (robot CoM relative to the ball centre in the torso frame, the paper's x_COM),
    command (vx, vy, wz) body frame, goal (x, y, yaw) world, prev_action [N m].
    """

    t: float
    gyro: np.ndarray
    imu_quat: np.ndarray
    v_B: np.ndarray
    p_iphone: np.ndarray
    com_B: np.ndarray
    command: np.ndarray
    goal: np.ndarray
    prev_action: np.ndarray


@dataclass
class Calibration:
    """Rigid transforms measured once at reset (servos hold the arms and head still).

    R_imu_torso: torso orientation in the imu frame, R_B_torso likewise for site B,
    iphone_offset: iPhone site minus ball centre, in torso coordinates [m].
    """

    R_imu_torso: np.ndarray
    R_B_torso: np.ndarray
    iphone_offset: np.ndarray
    wheel_ctrlrange: np.ndarray  # (3, 2) N m
    dt: float = CONTROL_DT


@runtime_checkable
class Controller(Protocol):
    """A wheel-torque controller at 100 Hz. LQR implements it; a PPO policy plugs in the same way."""

    name: str

    def reset(self, spec: TrialSpec, calib: Calibration) -> None:
        """Called once per trial before the first step."""

    def act(self, obs: Observation) -> np.ndarray:
        """Wheel torques [N m], shape (3,), in the order wheel_0..2 (clipped to the motor limits)."""

    # Optional: ``trial_extra() -> dict`` is stored in ``TrialResult.extra`` after the trial.


def calibrate(m: mujoco.MjModel, d: mujoco.MjData, idx: RobotIndex) -> Calibration:
    Rt = d.xmat[idx.torso].reshape(3, 3)
    Ri = d.site_xmat[idx.site_imu].reshape(3, 3)
    RB = d.site_xmat[idx.site_B].reshape(3, 3)
    off = Rt.T @ (d.site_xpos[idx.site_iphone] - d.xpos[idx.ball])
    rng = np.array([m.actuator_ctrlrange[a] if m.actuator_ctrllimited[a] else [-np.inf, np.inf]
                    for a in idx.wheel_actuators], dtype=float)
    return Calibration(R_imu_torso=Ri.T @ Rt, R_B_torso=RB.T @ Rt, iphone_offset=off, wheel_ctrlrange=rng,
                       dt=CONTROL_DT)


def com_in_body(m: mujoco.MjModel, d: mujoco.MjData, idx: RobotIndex) -> np.ndarray:
    """The paper's x_COM: whole-robot CoM (ball excluded) minus ball centre, in the torso frame [m]."""
    com = d.subtree_com[idx.torso]
    return d.xmat[idx.torso].reshape(3, 3).T @ (com - d.xpos[idx.ball])


def observe(m: mujoco.MjModel, d: mujoco.MjData, idx: RobotIndex, spec: TrialSpec, rng: np.random.Generator,
            prev_action: np.ndarray) -> Observation:
    gyro = idx.sensor(d, "imu_gyro").copy()
    if spec.gyro_noise > 0:
        gyro += rng.normal(0.0, spec.gyro_noise, size=3)
    return Observation(t=float(d.time), gyro=gyro, imu_quat=idx.sensor(d, "imu_quat").copy(),
                       v_B=idx.sensor(d, "B_vel").copy(), p_iphone=idx.sensor(d, "iphone_pos").copy(),
                       com_B=com_in_body(m, d, idx), command=np.asarray(spec.command, float),
                       goal=np.asarray(spec.goal, float), prev_action=np.asarray(prev_action, float).copy())


# --------------------------------------------------------------------------- reset and run
def reset_trial(m: mujoco.MjModel, spec: TrialSpec, idx: RobotIndex | None = None) -> mujoco.MjData:
    """MjData at the trial's initial state.

    Arms/head at their targets, contacts settled upright; then yaw, roll and pitch
    (R = Rz(yaw) Ry(pitch) Rx(roll), about the ball centre), the xy offset, and the
    velocities as ``spec.velocity_reset`` says (VELOCITY_RESETS): by default the ball rolls
    without slip at v, the torso turns at w (body frame) about the ball centre, wheel and
    roller rates satisfy the wheel-ball contacts.
    """
    idx = idx or RobotIndex.from_model(m)
    arms = np.asarray(spec.arm_targets) if spec.arm_targets is not None else np.zeros(len(idx.arm_joints))
    d = upright_data(m, idx, arm_targets=arms)
    q = _set_rigid_pose(m, d.qpos, idx, np.array([spec.xy[0], spec.xy[1], 0.0]),
                        rot_from_euler_zyx(spec.roll, spec.pitch, spec.yaw))
    d.qpos[:] = q
    d.qvel[:] = 0.0
    mujoco.mj_forward(m, d)
    if spec.velocity_reset == "torso":
        d.qvel[:] = torso_only_velocity(m, d, idx, np.array([spec.v[0], spec.v[1], 0.0]), np.asarray(spec.w, float))
    else:
        w_world = d.xmat[idx.torso].reshape(3, 3) @ np.asarray(spec.w, float)
        d.qvel[:] = lift_velocity(m, d, idx, np.array([spec.v[0], spec.v[1], *w_world]))
    for a, target in zip(idx.arm_actuators, arms):
        d.ctrl[a] = target
    mujoco.mj_forward(m, d)
    return d


def torso_only_velocity(m: mujoco.MjModel, d: mujoco.MjData, idx: RobotIndex, v: np.ndarray,
                        w_body: np.ndarray) -> np.ndarray:
    """Full qvel with only the torso moving: its point at the ball centre at ``v`` [m/s, world]
    and angular velocity ``w_body`` [rad/s, torso frame]; every other dof (ball, wheels,
    rollers, arms) at rest."""
    qv = np.zeros(m.nv)
    Rt = d.xmat[idx.torso].reshape(3, 3)
    w_world = Rt @ w_body
    qv[idx.torso_dadr:idx.torso_dadr + 3] = v + np.cross(w_world, d.xpos[idx.torso] - d.xpos[idx.ball])
    qv[idx.torso_dadr + 3:idx.torso_dadr + 6] = w_body
    return qv


@dataclass
class TrialResult:
    """Recorded at 100 Hz (after each control step), SI units; see docs/benchmark.md."""

    spec: TrialSpec
    success: bool
    steps: int
    t: np.ndarray
    v_body: np.ndarray  # (n, 2) true velocimeter x, y in frame B [m/s]
    wz_body: np.ndarray  # (n,) true torso yaw rate, body z [rad/s]
    pos: np.ndarray  # (n, 2) ball centre xy world [m]
    vel: np.ndarray  # (n, 2) ball centre velocity xy world [m/s]
    yaw: np.ndarray  # (n,) rad
    tilt: np.ndarray  # (n, 2) roll, pitch [rad]
    torque: np.ndarray  # (n, 3) applied wheel torques [N m]
    wall_s: float = 0.0
    extra: dict = field(default_factory=dict)

    def summary(self) -> dict:
        return {"trial": self.spec.trial, "success": self.success, "steps": self.steps, "wall_s": self.wall_s,
                "command": list(self.spec.command)}


def run_trial(m: mujoco.MjModel, spec: TrialSpec, controller: Controller) -> TrialResult:
    """Run one trial of the protocol in the full model (no virtual joint), 100 Hz control."""
    import time as _time

    t0 = _time.perf_counter()
    idx = RobotIndex.from_model(m)
    mt = trial_model(m, spec)
    d = reset_trial(mt, spec, idx)
    nsub = max(1, int(round(CONTROL_DT / mt.opt.timestep)))
    rng = np.random.default_rng(spec.seed)
    calib = calibrate(mt, d, idx)
    controller.reset(spec, calib)
    H = spec.horizon or HORIZON[spec.task]
    wa = list(idx.wheel_actuators)
    lo, hi = calib.wheel_ctrlrange[:, 0], calib.wheel_ctrlrange[:, 1]
    rec = {k: [] for k in ("t", "vb", "wz", "pos", "vel", "yaw", "tilt", "u")}
    prev = np.zeros(3)
    success = True
    vel6 = np.zeros(6)
    steps = 0
    for k in range(H):
        obs = observe(mt, d, idx, spec, rng, prev)
        u = np.clip(np.asarray(controller.act(obs), float).reshape(3), lo, hi)
        d.ctrl[wa] = u
        for _ in range(nsub):
            mujoco.mj_step(mt, d)
        steps = k + 1
        R = d.xmat[idx.torso].reshape(3, 3)
        roll, pitch, yaw = euler_zyx(R)
        mujoco.mj_objectVelocity(mt, d, mujoco.mjtObj.mjOBJ_BODY, idx.ball, vel6, 0)
        w6 = np.zeros(6)
        mujoco.mj_objectVelocity(mt, d, mujoco.mjtObj.mjOBJ_BODY, idx.torso, w6, 1)
        rec["t"].append(d.time)
        rec["vb"].append(idx.sensor(d, "B_vel")[:2].copy())
        rec["wz"].append(w6[2])
        rec["pos"].append(d.xpos[idx.ball][:2].copy())
        rec["vel"].append(vel6[3:5].copy())
        rec["yaw"].append(yaw)
        rec["tilt"].append((roll, pitch))
        rec["u"].append(u)
        prev = u
        if abs(roll) > TILT_LIMIT or abs(pitch) > TILT_LIMIT or not np.isfinite(d.qpos).all():
            success = False
            break
    arr = {k: np.asarray(v, float) for k, v in rec.items()}
    extra = controller.trial_extra() if hasattr(controller, "trial_extra") else {}  # e.g. imitation data
    return TrialResult(spec=spec, success=success, steps=steps, t=arr["t"], v_body=arr["vb"].reshape(-1, 2),
                       wz_body=arr["wz"], pos=arr["pos"].reshape(-1, 2), vel=arr["vel"].reshape(-1, 2),
                       yaw=arr["yaw"], tilt=arr["tilt"].reshape(-1, 2), torque=arr["u"].reshape(-1, 3),
                       wall_s=_time.perf_counter() - t0, extra=extra)
