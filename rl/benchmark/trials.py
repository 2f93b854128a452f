"""The paper's benchmark protocol: tasks, difficulty levels, resets, commands, one trial.

Shared by the LQR baseline and the RL policy.  Everything random is drawn
from numpy Generators derived from one seed, so a (task, level, trials, seed) tuple
fixes every trial exactly, whichever process runs it.

Units: SI (m, s, rad, N m) everywhere; metrics convert to cm/s and 1e-2 rad/s.
"""

from __future__ import annotations

import copy
import math
from dataclasses import dataclass, field

import mujoco
import numpy as np

from model_gen import names as N
from model_gen.index import RobotIndex, com_in_torso
from model_gen.names import FREE_ANG, at
from model_gen.rotations import euler_zyx, rot_from_euler_zyx
from rl.control.linearize import lift_velocity, set_rigid_pose, upright_data
from rl.randomization import apply_randomization, set_ball_floor_friction
from rl.tasks import (
    COMMAND_RANGE,
    CONTROL_DT,
    HORIZON,
    LEVEL_SPECS,
    TASKS,
    TILT_LIMIT,
    VELOCITY_RESETS,
    Calibration,
    Controller,
    Observation,
    ScenarioError,
    TrialSpec,
    physics_steps,
)


def masked_command_update(
    x: np.ndarray, rng: np.random.Generator, vrange: tuple[float, float] = COMMAND_RANGE
) -> np.ndarray:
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


def make_trials(
    task: str, level: int, n: int, seed: int, m: mujoco.MjModel | None = None, velocity_reset: str = "rolling"
) -> list[TrialSpec]:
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
        ranges = RobotIndex.from_model(m).arm_ranges
    trials = []
    for k, rng in enumerate(trial_seqs):
        if task == "velocity":
            yaw = rng.uniform(-math.pi, math.pi)
            xy = (0.0, 0.0)
        else:
            yaw = rng.uniform(-math.pi / 6, math.pi / 6)
            xy = tuple(float(a) for a in rng.uniform(-0.5, 0.5, size=2))
        tilt = np.radians(lv.tilt_range_deg)
        roll, pitch = rng.uniform(-tilt, tilt, size=2) if lv.tilt_range_deg > 0 else (0.0, 0.0)
        v = tuple(float(a) for a in rng.uniform(-0.5, 0.5, size=2))
        w = tuple(float(a) for a in rng.uniform(-0.1, 0.1, size=3))
        if velocity_reset == "rest":
            v, w = (0.0, 0.0), (0.0, 0.0, 0.0)
        arms = tuple(float(rng.uniform(lo, hi)) for lo, hi in ranges) if ranges is not None else None
        torsion = float(rng.uniform(*lv.torsion_range)) if lv.torsion_range else None
        trials.append(
            TrialSpec(
                task=task,
                level=level,
                trial=k,
                seed=int(rng.integers(2**31 - 1)),
                command=tuple(float(c) for c in commands[k]),
                goal=(0.0, 0.0, 0.0),
                yaw=float(yaw),
                roll=float(roll),
                pitch=float(pitch),
                xy=xy,
                v=v,
                w=w,
                arm_targets=arms,
                torsion=torsion,
                horizon=HORIZON[task],
                velocity_reset=velocity_reset,
            )
        )
    return trials


def trial_model(m: mujoco.MjModel, spec: TrialSpec) -> mujoco.MjModel:
    """Copy of ``m`` with this trial's model changes: its friction values (``spec.randomization``), then the
    level's (level 2: torsional friction)."""
    out = copy.deepcopy(m)
    if spec.randomization:
        apply_randomization(out, RobotIndex.from_model(out), spec.randomization)
    if spec.torsion is not None:
        set_ball_floor_friction(out, RobotIndex.from_model(out), torsion=spec.torsion)
    return out


def calibrate(m: mujoco.MjModel, d: mujoco.MjData, idx: RobotIndex) -> Calibration:
    Rt = d.xmat[idx.torso].reshape(3, 3)
    Ri = d.site_xmat[idx.site_imu].reshape(3, 3)
    RB = d.site_xmat[idx.site_B].reshape(3, 3)
    off = Rt.T @ (d.site_xpos[idx.site_iphone] - d.xpos[idx.ball])
    rng = np.array(
        [m.actuator_ctrlrange[a] if m.actuator_ctrllimited[a] else [-np.inf, np.inf] for a in idx.wheel_actuators],
        dtype=float,
    )
    return Calibration(
        R_imu_torso=Ri.T @ Rt, R_B_torso=RB.T @ Rt, iphone_offset=off, wheel_ctrlrange=rng, dt=CONTROL_DT
    )


class KnownCom:
    """x_COM as a robot's software computes it: the masses and centres of mass of its own model
    (``belief``) at the simulated joint angles, not those of the simulated robot.

    On the benchmark's own model the two are the same; on a twin with a concealed torso CoM or mass
    the simulated x_COM would hand the controller the concealed value (a real robot computes it
    from its CAD and its encoders). ``belief`` must have the simulated model's joints (same names,
    same order)."""

    def __init__(self, belief: mujoco.MjModel, simulated: mujoco.MjModel) -> None:
        names = [mujoco.mj_id2name(belief, mujoco.mjtObj.mjOBJ_JOINT, j) for j in range(belief.njnt)]
        sim = [mujoco.mj_id2name(simulated, mujoco.mjtObj.mjOBJ_JOINT, j) for j in range(simulated.njnt)]
        if names != sim or belief.nq != simulated.nq:
            missing = sorted(set(sim) ^ set(names)) or ["(same names, other order or sizes)"]
            raise ScenarioError(
                "the controller's own model does not have the simulated robot's joints: " + ", ".join(missing[:8])
            )
        self.m = belief
        self.d = mujoco.MjData(belief)
        self.idx = RobotIndex.from_model(belief)

    def __call__(self, d: mujoco.MjData) -> np.ndarray:
        """x_COM [m] in the torso frame at the joint positions of ``d``."""
        self.d.qpos[:] = d.qpos
        mujoco.mj_kinematics(self.m, self.d)
        mujoco.mj_comPos(self.m, self.d)
        return com_in_torso(self.m, self.d, self.idx)


def observe(
    m: mujoco.MjModel,
    d: mujoco.MjData,
    idx: RobotIndex,
    spec: TrialSpec,
    rng: np.random.Generator,
    prev_action: np.ndarray,
    known_com: KnownCom | None = None,
) -> Observation:
    """The sensors of one control step; x_COM from ``known_com`` (the robot's own model) when given,
    else from the simulated model itself."""
    gyro = idx.sensor(d, N.SENSOR_GYRO).copy()
    if spec.gyro_noise > 0:
        gyro += rng.normal(0.0, spec.gyro_noise, size=3)
    return Observation(
        t=float(d.time),
        gyro=gyro,
        imu_quat=idx.sensor(d, N.SENSOR_IMU_QUAT).copy(),
        v_B=idx.sensor(d, N.SENSOR_B_VEL).copy(),
        p_iphone=idx.sensor(d, N.SENSOR_IPHONE_POS).copy(),
        com_B=known_com(d) if known_com is not None else com_in_torso(m, d, idx),
        command=np.asarray(spec.command, float),
        goal=np.asarray(spec.goal, float),
        prev_action=np.asarray(prev_action, float).copy(),
    )


def reset_trial(m: mujoco.MjModel, spec: TrialSpec, idx: RobotIndex | None = None) -> mujoco.MjData:
    """MjData at the trial's initial state.

    Arms/head at their targets, contacts settled upright; then yaw, roll and pitch
    (R = Rz(yaw) Ry(pitch) Rx(roll), about the ball centre), the xy offset, and the
    velocities as ``spec.velocity_reset`` says (VELOCITY_RESETS): by default the ball rolls
    without slip at v, the torso turns at w (body frame) about the ball centre, wheel and
    roller rates satisfy the wheel-ball contacts.
    """
    idx = idx or RobotIndex.from_model(m).require_free_ball()
    arms = np.asarray(spec.arm_targets) if spec.arm_targets is not None else np.zeros(len(idx.arm_joints))
    d = upright_data(m, idx, arm_targets=arms)
    q = set_rigid_pose(
        m, d.qpos, idx, np.array([spec.xy[0], spec.xy[1], 0.0]), rot_from_euler_zyx(spec.roll, spec.pitch, spec.yaw)
    )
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


def torso_only_velocity(
    m: mujoco.MjModel, d: mujoco.MjData, idx: RobotIndex, v: np.ndarray, w_body: np.ndarray
) -> np.ndarray:
    """Full qvel with only the torso moving: its point at the ball centre at ``v`` [m/s, world]
    and angular velocity ``w_body`` [rad/s, torso frame]; every other dof (ball, wheels,
    rollers, arms) at rest."""
    qv = np.zeros(m.nv)
    Rt = d.xmat[idx.torso].reshape(3, 3)
    w_world = Rt @ w_body
    qv[idx.torso_dadr : idx.torso_dadr + 3] = v + np.cross(w_world, d.xpos[idx.torso] - d.xpos[idx.ball])
    qv[at(idx.torso_dadr, FREE_ANG)] = w_body
    return qv


@dataclass
class TrialResult:
    """Recorded at 100 Hz (after each control step), SI units; see docs/protocol.md."""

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
        return {
            "trial": self.spec.trial,
            "success": self.success,
            "steps": self.steps,
            "wall_s": self.wall_s,
            "command": list(self.spec.command),
        }


def run_trial(
    m: mujoco.MjModel, spec: TrialSpec, controller: Controller, known_com: KnownCom | None = None
) -> TrialResult:
    """Run one trial of the protocol in the full model (no virtual joint), 100 Hz control; ``known_com``:
    the controller's own x_COM (default: the simulated model's, i.e. the controller knows the robot)."""
    import time as _time

    t0 = _time.perf_counter()
    idx = RobotIndex.from_model(m).require_free_ball()
    mt = trial_model(m, spec)
    d = reset_trial(mt, spec, idx)
    nsub = physics_steps(mt)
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
        obs = observe(mt, d, idx, spec, rng, prev, known_com)
        u = np.clip(np.asarray(controller.act(obs), float).reshape(N.N_WHEELS), lo, hi)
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
        rec["vb"].append(idx.sensor(d, N.SENSOR_B_VEL)[:2].copy())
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
    return TrialResult(
        spec=spec,
        success=success,
        steps=steps,
        t=arr["t"],
        v_body=arr["vb"].reshape(-1, 2),
        wz_body=arr["wz"],
        pos=arr["pos"].reshape(-1, 2),
        vel=arr["vel"].reshape(-1, 2),
        yaw=arr["yaw"],
        tilt=arr["tilt"].reshape(-1, 2),
        torque=arr["u"].reshape(-1, 3),
        wall_s=_time.perf_counter() - t0,
        extra=extra,
    )
