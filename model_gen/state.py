"""Whole-robot states of the generated ballbot: rigid poses about the ball centre, no-slip velocities, settled rest.

Shared by everything that places the robot in a state it did not reach by simulation: the
benchmark's trial resets, the linearization around upright, the environments, and the robot
diagnosis's restarts from measured states. Units: SI (m, rad, m/s, rad/s).
"""

from __future__ import annotations

import mujoco
import numpy as np

from model_gen.index import RobotIndex
from model_gen.names import FREE_ANG, FREE_QUAT, at
from model_gen.rotations import mat_from_quat, quat_from_mat, rot_from_euler_zyx
from model_gen.settle import Hold, settle_held


def set_rigid_pose(m: mujoco.MjModel, q: np.ndarray, idx: RobotIndex, dp: np.ndarray, Rd: np.ndarray) -> np.ndarray:
    """Return qpos with the whole robot translated by dp and the torso rotated by Rd about the ball centre."""
    q = q.copy()
    c = q[idx.ball_qadr : idx.ball_qadr + 3].copy()
    pt = q[idx.torso_qadr : idx.torso_qadr + 3]
    Rt = mat_from_quat(q[at(idx.torso_qadr, FREE_QUAT)])
    q[idx.torso_qadr : idx.torso_qadr + 3] = c + dp + Rd @ (pt - c)
    q[at(idx.torso_qadr, FREE_QUAT)] = quat_from_mat(Rd @ Rt)
    q[idx.ball_qadr : idx.ball_qadr + 3] = c + dp
    return q


def ball_contact_jacobians(
    m: mujoco.MjModel, d: mujoco.MjData, ball: int, ball_geoms, with_floor: bool
) -> list[np.ndarray]:
    """Per contact between a ball geom and another geom, the (3, nv) Jacobian of the other body's
    point velocity minus the ball's at the contact point [m/s per unit qvel]; contacts with the
    floor (the world body) only when ``with_floor``."""
    bg = set(ball_geoms)
    rows = []
    for i in range(d.ncon):
        c = d.contact[i]
        g1, g2 = int(c.geom[0]), int(c.geom[1])
        if (g1 in bg) == (g2 in bg):
            continue
        other = g2 if g1 in bg else g1
        if not with_floor and m.geom_bodyid[other] == 0:
            continue
        ja, jb = np.zeros((3, m.nv)), np.zeros((3, m.nv))
        mujoco.mj_jac(m, d, ja, None, c.pos, ball)
        mujoco.mj_jac(m, d, jb, None, c.pos, int(m.geom_bodyid[other]))
        rows.append(jb - ja)
    return rows


def match_passive_rates(
    m: mujoco.MjModel, d: mujoco.MjData, ball: int, ball_geoms, passive_dofs, qvel: np.ndarray
) -> np.ndarray:
    """``qvel`` with the passive (wheel/roller) joint rates set, by least squares, so that the
    relative velocity is zero at every contact between the ball and the robot (no slip)."""
    qv = np.array(qvel, dtype=float)
    pas = list(passive_dofs)
    rows = ball_contact_jacobians(m, d, ball, ball_geoms, with_floor=False)
    if not rows or not pas:
        return qv
    Jrel = np.vstack(rows)
    qv[pas] = 0.0
    qv[pas] = np.linalg.lstsq(Jrel[:, pas], -Jrel @ qv, rcond=None)[0]
    return qv


def lift_velocity(m: mujoco.MjModel, d: mujoco.MjData, idx: RobotIndex, zv: np.ndarray) -> np.ndarray:
    """Full qvel (length nv) for reduced velocity ``zv = [vx, vy, wx, wy, wz]`` (world frame at yaw 0).

    Ball rolls on the floor without slip and without spin, the torso moves with the
    ball and rotates about its centre, and the wheel/roller rates are the least-squares
    (minimum-norm) solution that zeros the relative velocity of every wheel-ball contact.
    """
    v = np.array([zv[0], zv[1], 0.0])
    wt = np.array([zv[2], zv[3], zv[4]])
    r = idx.ball_radius
    qv = np.zeros(m.nv)
    Rb = d.xmat[idx.ball].reshape(3, 3)
    Rt = d.xmat[idx.torso].reshape(3, 3)
    wb = np.cross([0.0, 0.0, 1.0], v) / r
    c = d.xpos[idx.ball]
    qv[idx.ball_dadr : idx.ball_dadr + 3] = v
    qv[at(idx.ball_dadr, FREE_ANG)] = Rb.T @ wb
    qv[idx.torso_dadr : idx.torso_dadr + 3] = v + np.cross(wt, d.xpos[idx.torso] - c)
    qv[at(idx.torso_dadr, FREE_ANG)] = Rt.T @ wt
    qv = match_passive_rates(m, d, idx.ball, idx.ball_geoms, idx.passive_dofs, qv)
    return qv


def upright_data(
    m: mujoco.MjModel,
    idx: RobotIndex | None = None,
    settle_steps: int = 400,
    arm_targets: np.ndarray | None = None,
    tilt: tuple[float, float] = (0.0, 0.0),
) -> mujoco.MjData:
    """MjData at rest at the origin, yaw 0, torso at ``tilt`` = (roll, pitch) [rad], contacts settled.

    The robot is stepped with the wheel torques at zero while the torso and ball are
    held in place (their horizontal motion and rotation reset every step), so that
    only contact penetration, servo sag and roller rest angles settle.
    """
    idx = idx or RobotIndex.from_model(m).require_free_ball()
    d = mujoco.MjData(m)
    mujoco.mj_resetData(m, d)
    q = d.qpos
    c = np.array([0.0, 0.0, q[idx.ball_qadr + 2]])
    off = q[idx.torso_qadr : idx.torso_qadr + 3] - q[idx.ball_qadr : idx.ball_qadr + 3]
    Rt = rot_from_euler_zyx(tilt[0], tilt[1], 0.0)
    qt = quat_from_mat(Rt)
    off = Rt @ off
    if arm_targets is not None:
        for k, (j, a) in enumerate(zip(idx.arm_joints, idx.arm_actuators)):
            q[m.jnt_qposadr[j]] = arm_targets[k]
            d.ctrl[a] = arm_targets[k]
    q[idx.ball_qadr : idx.ball_qadr + 3] = [0.0, 0.0, c[2]]
    q[at(idx.ball_qadr, FREE_QUAT)] = [1, 0, 0, 0]
    q[idx.torso_qadr : idx.torso_qadr + 3] = [off[0], off[1], c[2] + off[2]]
    q[at(idx.torso_qadr, FREE_QUAT)] = qt
    holds = [Hold(idx.ball_qadr, np.zeros(2), np.array([1.0, 0.0, 0.0, 0.0])), Hold(idx.torso_qadr, off[:2].copy(), qt)]
    keep = {idx.ball_dadr + 2: 0.5, idx.torso_dadr + 2: 0.5, **{int(m.jnt_dofadr[j]): 0.5 for j in idx.arm_joints}}
    settle_held(m, d, settle_steps, holds, keep)
    d.qvel[:] = 0.0
    d.time = 0.0
    restart_history(m, d)
    mujoco.mj_forward(m, d)
    return d


def restart_history(m: mujoco.MjModel, d: mujoco.MjData) -> None:
    """Re-stamp the delay buffers (actuator ``delay``, sensor ``delay``/``interval``) at ``d.time``.

    After ``d.time`` is set back (upright_data settles, then starts the clock at 0), the buffers
    still hold samples stamped with the settling times, which MuJoCo takes as newer than
    t - delay: the delay would not act until the clock caught up (0.8 s). The buffers are
    refilled as MjData starts them (samples at t - nsample dt ... t - dt) with the values held
    now (``ctrl``; the sensor readings). No-op for a model without delays.
    """
    if m.nhistory == 0:
        return
    dt = m.opt.timestep
    for a in range(m.nu):
        n = int(m.actuator_history[a, 0])
        if n > 0:
            times = (d.time - dt * np.arange(n, 0, -1)).reshape(n, 1)
            mujoco.mj_initCtrlHistory(m, d, a, times, np.full((n, 1), float(d.ctrl[a])))
    if any(int(m.sensor_history[i, 0]) > 0 for i in range(m.nsensor)):
        mujoco.mj_forward(m, d)
        for i in range(m.nsensor):
            n = int(m.sensor_history[i, 0])
            if n > 0:
                adr, dim = int(m.sensor_adr[i]), int(m.sensor_dim[i])
                times = (d.time - dt * np.arange(n, 0, -1)).reshape(n, 1)
                values = np.ascontiguousarray(np.tile(d.sensordata[adr : adr + dim], (n, 1)))
                mujoco.mj_initSensorHistory(m, d, i, times, values, float(d.time))
