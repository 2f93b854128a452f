"""Prediction from measured states: restart the MuJoCo robot at recorded instants and roll the recorded torques forward.

A balancing robot is unstable, so a free run of its recorded commands leaves the recording
within a second. Instead, at each restart instant the full MuJoCo state is rebuilt from the
sensors (:func:`restart_state`): the torso orientation from the IMU quaternion through the
IMU's mounting, the torso angular velocity from the gyro, the wheel angles and rates from the
motors, the ball position from localisation (or the origin: the floor is uniform), and the
ball's angular velocity together with the roller rates as the least-squares solution of the
no-slip conditions at every wheel-ball contact and the ball-floor contact. The recorded wheel
torques (through the command path: delay, per-wheel torque scale) are then simulated over a
horizon with :func:`mujoco.rollout.rollout` (batched, multi-threaded), and the predicted
sensor signals are compared with the recorded ones at the recorded time stamps.

Units: SI, radians; rates in rad/s; torques in N m.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field, replace

import mujoco
import mujoco.rollout
import numpy as np

from model_gen.index import RobotIndex
from model_gen.names import FREE_ANG, FREE_QUAT, at
from model_gen.robot import wheel_ball_normal_force
from model_gen.rotations import (
    euler_zyx_array,
    euler_zyx_from_quats,
    mat_from_quat,
    mats_from_quats,
    rot_from_euler_zyx,
    wrap_angle,
)
from model_gen.state import ball_contact_jacobians, set_rigid_pose, upright_data
from robot_sysid.recording import RobotRecording

SIGNALS = ("tilt", "yaw", "gyro", "wheel_rate", "position")
SIGNAL_UNITS = {"tilt": "rad", "yaw": "rad", "gyro": "rad/s", "wheel_rate": "rad/s", "position": "m"}
SIGNAL_COMPONENTS = {
    "tilt": ("roll", "pitch"),
    "yaw": ("yaw",),
    "gyro": ("gyro_x", "gyro_y", "gyro_z"),
    "wheel_rate": ("qd_0", "qd_1", "qd_2"),
    "position": ("x", "y"),
}


@dataclass(frozen=True)
class CommandSensorPath:
    """What lies between the model and the recording outside the MJCF body tree.

    imu_tilt: (roll, pitch) [rad] of the IMU relative to the model's ``imu`` site; gyro_bias
    [rad/s, IMU frame]; latency [s] from the recorded command to the motor torque;
    torque_scale: per-wheel ratio of the delivered to the commanded torque (of a duty-driven wheel: to the
    commanded duty, the voltage it puts on the motor); limit_scale: the largest command the driver delivers
    over the wheel actuator's own limit (its ctrlrange: a duty-driven wheel's voltage limit), the recorded
    commands clipped there before the torque scale.
    """

    imu_tilt: tuple[float, float] = (0.0, 0.0)
    gyro_bias: tuple[float, float, float] = (0.0, 0.0, 0.0)
    latency: float = 0.0
    torque_scale: tuple[float, ...] = (1.0, 1.0, 1.0)
    limit_scale: float = 1.0

    def imu_rotation(self) -> np.ndarray:
        """Rotation from the mounted IMU frame to the model's imu site frame."""
        return rot_from_euler_zyx(self.imu_tilt[0], self.imu_tilt[1], 0.0)


@dataclass(frozen=True)
class Windows:
    """Restart instants and horizons: sample indices ``start`` and ``H`` samples predicted after each."""

    start: np.ndarray  # (nw,) sample index of each restart
    horizon: int  # samples predicted after each restart
    horizon_s: float  # s, nominal horizon

    def subset(self, mask: np.ndarray) -> Windows:
        return replace(self, start=self.start[np.asarray(mask, bool)])


def make_windows(rec: RobotRecording, horizon_s: float = 0.3, stride_s: float = 0.25) -> Windows:
    """Restarts every ``stride_s`` seconds, each predicting ``horizon_s`` seconds (whole samples)."""
    dt = float(np.median(np.diff(rec.t)))
    H = max(2, int(round(horizon_s / dt)))
    starts = []
    t_next = rec.t[0]
    for k in range(len(rec.t) - H - 1):
        if rec.t[k] >= t_next:
            starts.append(k)
            t_next = rec.t[k] + stride_s
    return Windows(start=np.asarray(starts, int), horizon=H, horizon_s=float(horizon_s))


@dataclass
class RestModel:
    """A model with what the restarts need precomputed: the settled rest pose and the IMU mounting."""

    m: mujoco.MjModel
    idx: RobotIndex
    rest_qpos: np.ndarray
    rest_ctrl: np.ndarray
    R_torso_rest: np.ndarray  # torso orientation at rest (world)
    S_imu: np.ndarray  # imu site orientation in the torso frame
    wheel_qadr: np.ndarray
    state_size: int
    wheel_normal_force: float  # N, summed wheel-ball normal force at rest
    wheel_radius: float  # m, wheel axis to its contact with the ball at rest
    yaw_inertia: float  # kg m^2, of everything above the ball about the vertical at rest (torso, wheels, arms)
    data: list[mujoco.MjData] = field(default_factory=list)
    # restart states by (restarts, IMU mounting, gyro bias): the other effects leave the rebuilt state unchanged
    restarts: dict[tuple, np.ndarray] = field(default_factory=dict)

    @classmethod
    def build(cls, m: mujoco.MjModel, nthread: int = 2) -> RestModel:
        idx = RobotIndex.from_model(m).require_free_ball()
        d = upright_data(m, idx)
        Rt = d.xmat[idx.torso].reshape(3, 3).copy()
        Ri = d.site_xmat[idx.site_imu].reshape(3, 3)
        return cls(
            m=m,
            idx=idx,
            rest_qpos=d.qpos.copy(),
            rest_ctrl=d.ctrl.copy(),
            R_torso_rest=Rt,
            S_imu=Rt.T @ Ri,
            wheel_qadr=np.array([m.jnt_qposadr[j] for j in idx.wheel_joints]),
            state_size=mujoco.mj_stateSize(m, mujoco.mjtState.mjSTATE_FULLPHYSICS),
            wheel_normal_force=wheel_ball_normal_force(m, d),
            wheel_radius=_wheel_radius(m, d, idx),
            yaw_inertia=_yaw_inertia(m, d, idx),
            data=[mujoco.MjData(m) for _ in range(max(1, nthread))],
        )


def _yaw_inertia(m: mujoco.MjModel, d: mujoco.MjData, idx: RobotIndex) -> float:
    """The mass matrix entry of the torso's yaw rate at rest (its free joint's local z, vertical upright) [kg m^2]."""
    M = np.zeros((m.nv, m.nv))
    mujoco.mj_fullM(m, d, M)
    k = idx.torso_dadr + 5
    return float(M[k, k])


def _wheel_radius(m: mujoco.MjModel, d: mujoco.MjData, idx: RobotIndex) -> float:
    """Distance from wheel 0's axis to its contact with the ball (on the ball toward the wheel) [m]."""
    j = idx.wheel_joints[0]
    c = d.xpos[idx.ball]
    to_wheel = d.xpos[int(m.jnt_bodyid[j])] - c
    rel = c + idx.ball_radius * to_wheel / np.linalg.norm(to_wheel) - d.xanchor[j]
    ax = d.xaxis[j]
    return float(np.linalg.norm(rel - ax * (rel @ ax)))


def restart_state(
    rm: RestModel, m: mujoco.MjModel, rec: RobotRecording, k: int, path: CommandSensorPath, d: mujoco.MjData
) -> np.ndarray:
    """The full physics state (mjSTATE_FULLPHYSICS) of ``m`` rebuilt from the sensors at sample ``k``."""
    idx = rm.idx
    S = rm.S_imu @ path.imu_rotation()
    Rt = mat_from_quat(rec.quat[k]) @ S.T
    xy = rec.xy[k] if rec.xy is not None else np.zeros(2)
    q = set_rigid_pose(m, rm.rest_qpos, idx, np.array([xy[0], xy[1], 0.0]), Rt @ rm.R_torso_rest.T)
    q[rm.wheel_qadr] = rec.q[k]
    mujoco.mj_resetData(m, d)
    d.qpos[:] = q
    d.qvel[:] = 0.0
    mujoco.mj_forward(m, d)
    w_body = S @ (rec.gyro[k] - np.asarray(path.gyro_bias))
    d.qvel[:] = no_slip_velocity(m, d, idx, Rt @ w_body, w_body, rec.qd[k])
    d.time = float(rec.t[k] - rec.t[0])
    d.ctrl[:] = rm.rest_ctrl
    state = np.empty(rm.state_size)
    mujoco.mj_getState(m, d, state, mujoco.mjtState.mjSTATE_FULLPHYSICS)
    return state


def no_slip_velocity(
    m: mujoco.MjModel, d: mujoco.MjData, idx: RobotIndex, w_world: np.ndarray, w_body: np.ndarray, wheel_rates
) -> np.ndarray:
    """qvel with the torso turning at ``w`` and the wheels at ``wheel_rates``; the ball's angular velocity
    and the roller rates solve, by least squares, zero relative velocity at every ball contact
    (wheel rollers and floor), the ball rolling on the floor and the torso carried by its centre."""
    r = idx.ball_radius
    c = d.xpos[idx.ball]
    Rb = d.xmat[idx.ball].reshape(3, 3)
    zr = np.array([0.0, 0.0, r])
    qv = np.zeros(m.nv)
    qv[at(idx.torso_dadr, FREE_ANG)] = w_body
    qv[idx.torso_dadr : idx.torso_dadr + 3] = np.cross(w_world, d.xpos[idx.torso] - c)
    qv[list(idx.wheel_dofs)] = wheel_rates
    rollers = [dof for dof in idx.passive_dofs if dof not in idx.wheel_dofs]
    G = np.zeros((m.nv, 3 + len(rollers)))
    for i in range(3):
        e = np.zeros(3)
        e[i] = 1.0
        lin = np.cross(e, zr)
        G[idx.ball_dadr : idx.ball_dadr + 3, i] = lin
        G[at(idx.ball_dadr, FREE_ANG), i] = Rb.T @ e
        G[idx.torso_dadr : idx.torso_dadr + 3, i] = lin
    for j, dof in enumerate(rollers):
        G[dof, 3 + j] = 1.0
    rows = ball_contact_jacobians(m, d, idx.ball, idx.ball_geoms, with_floor=True)
    if not rows:
        # no contact (the ball in the air): roll without slip on the floor, no spin, rollers at rest
        return qv
    J = np.vstack(rows)
    x = np.linalg.lstsq(J @ G, -J @ qv, rcond=None)[0]
    return qv + G @ x


def restart_states(
    rm: RestModel, m: mujoco.MjModel, rec: RobotRecording, windows: Windows, path: CommandSensorPath
) -> np.ndarray:
    """Restart states of all windows (cached: only the IMU mounting and the gyro bias change them).

    The body-tree effects (inertial frames, friction, gear, frictionloss) leave the kinematics, the
    contacts and so the rebuilt state unchanged, so the state built on the nominal model serves."""
    key = (id(rec), windows.start.tobytes(), tuple(path.imu_tilt), tuple(path.gyro_bias))
    if key not in rm.restarts:
        if len(rm.restarts) > 64:
            rm.restarts.clear()
        d = rm.data[0]
        rm.restarts[key] = np.stack([restart_state(rm, rm.m, rec, int(k), path, d) for k in windows.start])
    return rm.restarts[key]


class Readings:
    """The sensor samples a restart reads (t, q, qd, quat, gyro, xy), as arrays over samples."""

    def __init__(self, t, q, qd, quat, gyro, xy):
        self.t, self.q, self.qd, self.quat, self.gyro, self.xy = t, q, qd, quat, gyro, xy


def command_controls(
    rm: RestModel, rec: RobotRecording, windows: Windows, path: CommandSensorPath, timestep: float
) -> tuple[np.ndarray, int]:
    """Per window the controls (nw, nstep, nu) and the step count: each physics step's wheel torque is the
    recorded zero-order-hold command (clipped at ``path.limit_scale`` of the actuator's range)
    delayed by ``path.latency``, averaged over the step, times the wheel's torque scale; arm and head
    servos hold their rest targets."""
    t = rec.t
    span = t[windows.start + windows.horizon] - t[windows.start]
    nstep = int(math.ceil(float(span.max()) / timestep - 1e-9)) + 1
    tau = clipped_commands(rm, rec.tau_cmd, path.limit_scale)
    # integral of the ZOH command at each sample time: F(t_k) = sum_{j<k} tau_j (t_{j+1} - t_j)
    F = np.vstack([np.zeros((1, tau.shape[1])), np.cumsum(tau[:-1] * np.diff(t)[:, None], axis=0)])

    def integral(tq: np.ndarray) -> np.ndarray:
        j = np.clip(np.searchsorted(t, tq, side="right") - 1, 0, len(t) - 1)
        before = tq < t[0]
        out = F[j] + tau[j] * (tq - t[j])[..., None]
        out[before] = 0.0  # no torque before the recording starts
        return out

    t0 = t[windows.start][:, None] + timestep * np.arange(nstep + 1)[None, :] - path.latency
    Fq = integral(t0)
    u = (Fq[:, 1:] - Fq[:, :-1]) / timestep * np.asarray(path.torque_scale)[None, None, :]
    ctrl = np.tile(rm.rest_ctrl, (len(windows.start), nstep, 1))
    ctrl[:, :, list(rm.idx.wheel_actuators)] = u
    return ctrl, nstep


def clipped_commands(rm: RestModel, tau: np.ndarray, limit_scale: float) -> np.ndarray:
    """The recorded wheel commands (n, 3) clipped to ``limit_scale`` times each wheel actuator's control range
    (unchanged at 1: the model's own ctrlrange clips them anyway, and unlimited actuators are never clipped)."""
    if limit_scale >= 1.0:
        return tau
    m, wa = rm.m, list(rm.idx.wheel_actuators)
    lim = np.where(m.actuator_ctrllimited[wa] > 0, np.abs(m.actuator_ctrlrange[wa]).max(axis=1), np.inf)
    return np.clip(tau, -limit_scale * lim, limit_scale * lim)


@dataclass
class Prediction:
    """Predicted minus measured signals per window: ``residual[signal]`` is (nw, H, components)."""

    residual: dict[str, np.ndarray]
    windows: Windows
    predicted: dict[str, np.ndarray]
    measured: dict[str, np.ndarray]


def measured_signals(rec: RobotRecording, windows: Windows) -> dict[str, np.ndarray]:
    """The recorded signals on the windows' predicted samples, (nw, H, components) each."""
    kk = windows.start[:, None] + np.arange(1, windows.horizon + 1)[None, :]
    eul = euler_zyx_from_quats(rec.quat)
    out = {
        "tilt": eul[kk][..., :2],
        "yaw": wrap_angle(eul[kk][..., 2:] - eul[windows.start][:, None, 2:]),
        "gyro": rec.gyro[kk],
        "wheel_rate": rec.qd[kk],
    }
    if rec.xy is not None:
        out["position"] = rec.xy[kk] - rec.xy[windows.start][:, None, :]
    return out


def predict(
    rm: RestModel,
    models: Sequence[mujoco.MjModel],
    paths: Sequence[CommandSensorPath],
    rec: RobotRecording,
    windows: Windows,
    nthread: int = 2,
) -> list[Prediction]:
    """One prediction per (model, path) pair, all windows, in one batched rollout."""
    m0 = rm.m
    h = float(m0.opt.timestep)
    states, ctrls, nsteps = [], [], []
    for m, path in zip(models, paths, strict=True):
        states.append(restart_states(rm, m, rec, windows, path))
        c, n = command_controls(rm, rec, windows, path, h)
        ctrls.append(c)
        nsteps.append(n)
    nstep = max(nsteps)
    ctrls = [np.concatenate([c, np.repeat(c[:, -1:], nstep - c.shape[1], axis=1)], axis=1) for c in ctrls]
    nw = len(windows.start)
    model_list = [m for m in models for _ in range(nw)]
    init = np.concatenate(states)
    control = np.concatenate(ctrls)
    state, _ = mujoco.rollout.rollout(model_list, _thread_data(rm, nthread), init, control, nstep=nstep)
    meas = measured_signals(rec, windows)
    out = []
    for b, path in enumerate(paths):
        st = state[b * nw : (b + 1) * nw]
        st0 = init[b * nw : (b + 1) * nw]
        pred = _signals_from_states(rm, st0, st, rec, windows, path, h)
        res = {s: pred[s] - meas[s] for s in pred if s in meas}
        res["yaw"] = wrap_angle(res["yaw"])
        out.append(Prediction(residual=res, windows=windows, predicted=pred, measured=meas))
    return out


def _thread_data(rm: RestModel, nthread: int) -> list[mujoco.MjData]:
    """One MjData per rollout thread (the rest model's, when it has enough)."""
    n = max(1, nthread)
    return rm.data[:n] if len(rm.data) >= n else [mujoco.MjData(rm.m) for _ in range(n)]


def rollout_states(
    rm: RestModel,
    m: mujoco.MjModel,
    path: CommandSensorPath,
    rec: RobotRecording,
    windows: Windows,
    init: np.ndarray,
    nthread: int = 2,
) -> tuple[np.ndarray, int]:
    """Roll ``m`` from ``init`` (one full physics state per window) under the recorded commands:
    the states after each physics step (nw, nstep, nstate) and nstep."""
    ctrl, nstep = command_controls(rm, rec, windows, path, float(m.opt.timestep))
    state, _ = mujoco.rollout.rollout([m] * len(windows.start), _thread_data(rm, nthread), init, ctrl, nstep=nstep)
    return state, nstep


def rollout_signals(
    rm: RestModel,
    m: mujoco.MjModel,
    path: CommandSensorPath,
    rec: RobotRecording,
    windows: Windows,
    init: np.ndarray,
    nthread: int = 2,
) -> dict[str, np.ndarray]:
    """The predicted signals of :func:`rollout_states` at the recorded sample times."""
    state, _ = rollout_states(rm, m, path, rec, windows, init, nthread)
    return _signals_from_states(rm, init, state, rec, windows, path, float(m.opt.timestep))


def _signals_from_states(
    rm: RestModel,
    st0: np.ndarray,
    st: np.ndarray,
    rec: RobotRecording,
    windows: Windows,
    path: CommandSensorPath,
    h: float,
) -> dict[str, np.ndarray]:
    """Predicted signals at the recorded sample times, linearly interpolated between physics steps."""
    m, idx = rm.m, rm.idx
    nq = m.nq
    qpos = np.concatenate([st0[:, None, 1 : 1 + nq], st[:, :, 1 : 1 + nq]], axis=1)
    qvel = np.concatenate([st0[:, None, 1 + nq : 1 + nq + m.nv], st[:, :, 1 + nq : 1 + nq + m.nv]], axis=1)
    ts = np.arange(qpos.shape[1]) * h  # time since the restart of each stored state
    kk = windows.start[:, None] + np.arange(1, windows.horizon + 1)[None, :]
    tq = rec.t[kk] - rec.t[windows.start][:, None]
    i = np.clip(np.floor(tq / h).astype(int), 0, len(ts) - 2)
    a = ((tq - ts[i]) / h)[..., None]
    rows = np.arange(len(windows.start))[:, None]

    def interp(x: np.ndarray) -> np.ndarray:
        return x[rows, i] * (1 - a) + x[rows, i + 1] * a

    S = rm.S_imu @ path.imu_rotation()
    quat = qpos[..., at(idx.torso_qadr, FREE_QUAT)]
    Rt = mats_from_quats(quat)
    eul = euler_zyx_array(Rt @ S)
    eul_q = interp(eul[..., :2])
    yaw = np.unwrap(eul[..., 2], axis=1)
    yaw_q = interp(yaw[..., None]) - yaw[:, :1, None]
    w_body = qvel[..., at(idx.torso_dadr, FREE_ANG)]
    gyro = np.einsum("ji,...j->...i", S, w_body) + np.asarray(path.gyro_bias)
    out = {
        "tilt": eul_q,
        "yaw": yaw_q,
        "gyro": interp(gyro),
        "wheel_rate": interp(qvel[..., list(idx.wheel_dofs)]),
    }
    if rec.xy is not None:
        xy = qpos[..., idx.ball_qadr : idx.ball_qadr + 2]
        out["position"] = interp(xy) - xy[:, :1]
    return out
