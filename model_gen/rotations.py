"""Rotations: 3x3 matrices, unit quaternions ``w, x, y, z`` (MuJoCo's order) and ZYX Euler angles, in radians.

Euler angles are (roll, pitch, yaw) of R = Rz(yaw) Ry(pitch) Rx(roll) (scipy ``as_euler('xyz')``),
pitch in [-pi/2, pi/2]. The scalar forms take and give one rotation (Python floats; the quaternion
conversions through MuJoCo); the array forms (``..._array``, plural names) work on stacks
(..., 3, 3) and (..., 4) with numpy.
"""

from __future__ import annotations

import math

import mujoco
import numpy as np


def rot_z(psi: float) -> np.ndarray:
    """Rotation matrix about z by ``psi`` [rad]."""
    c, s = math.cos(psi), math.sin(psi)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def euler_zyx(R: np.ndarray) -> tuple[float, float, float]:
    """(roll, pitch, yaw) [rad] of one rotation matrix R = Rz(yaw) Ry(pitch) Rx(roll)."""
    yaw = math.atan2(R[1, 0], R[0, 0])
    pitch = math.asin(max(-1.0, min(1.0, -R[2, 0])))
    roll = math.atan2(R[2, 1], R[2, 2])
    return roll, pitch, yaw


def euler_zyx_array(R: np.ndarray) -> np.ndarray:
    """(..., 3, 3) rotation matrices -> (..., 3) roll, pitch, yaw [rad] (R = Rz(yaw) Ry(pitch) Rx(roll))."""
    roll = np.arctan2(R[..., 2, 1], R[..., 2, 2])
    pitch = -np.arcsin(np.clip(R[..., 2, 0], -1.0, 1.0))
    yaw = np.arctan2(R[..., 1, 0], R[..., 0, 0])
    return np.stack([roll, pitch, yaw], axis=-1)


def rot_from_euler_zyx(roll: float, pitch: float, yaw: float) -> np.ndarray:
    """Rotation matrix Rz(yaw) Ry(pitch) Rx(roll) of angles [rad]."""
    cr, sr, cp, sp = math.cos(roll), math.sin(roll), math.cos(pitch), math.sin(pitch)
    Rx = np.array([[1, 0, 0], [0, cr, -sr], [0, sr, cr]])
    Ry = np.array([[cp, 0, sp], [0, 1, 0], [-sp, 0, cp]])
    return rot_z(yaw) @ Ry @ Rx


def quat_from_mat(R: np.ndarray) -> np.ndarray:
    """Unit quaternion (w, x, y, z) of one rotation matrix (MuJoCo's ``mju_mat2Quat``)."""
    q = np.zeros(4)
    mujoco.mju_mat2Quat(q, np.ascontiguousarray(R, dtype=float).reshape(9))
    return q


def mat_from_quat(q: np.ndarray) -> np.ndarray:
    """Rotation matrix of one unit quaternion (w, x, y, z) (MuJoCo's ``mju_quat2Mat``)."""
    R = np.zeros(9)
    mujoco.mju_quat2Mat(R, np.asarray(q, dtype=float))
    return R.reshape(3, 3)


def mats_from_quats(q: np.ndarray) -> np.ndarray:
    """(..., 4) quaternions (w, x, y, z; normalised first) -> (..., 3, 3) rotation matrices."""
    q = q / np.linalg.norm(q, axis=-1, keepdims=True)
    w, x, y, z = q[..., 0], q[..., 1], q[..., 2], q[..., 3]
    R = np.empty((*q.shape[:-1], 3, 3))
    R[..., 0, 0] = 1 - 2 * (y * y + z * z)
    R[..., 0, 1] = 2 * (x * y - w * z)
    R[..., 0, 2] = 2 * (x * z + w * y)
    R[..., 1, 0] = 2 * (x * y + w * z)
    R[..., 1, 1] = 1 - 2 * (x * x + z * z)
    R[..., 1, 2] = 2 * (y * z - w * x)
    R[..., 2, 0] = 2 * (x * z - w * y)
    R[..., 2, 1] = 2 * (y * z + w * x)
    R[..., 2, 2] = 1 - 2 * (x * x + y * y)
    return R


def euler_zyx_from_quats(q: np.ndarray) -> np.ndarray:
    """(..., 4) quaternions (w, x, y, z) -> (..., 3) roll, pitch, yaw [rad] (through the rotation matrices)."""
    return euler_zyx_array(mats_from_quats(q))


def quats_from_euler_zyx(rpy: np.ndarray) -> np.ndarray:
    """(..., 3) roll, pitch, yaw [rad] -> (..., 4) unit quaternions (w, x, y, z) of Rz(yaw) Ry(pitch) Rx(roll)."""
    rpy = np.asarray(rpy, dtype=float)
    cr, sr = np.cos(rpy[..., 0] / 2), np.sin(rpy[..., 0] / 2)
    cp, sp = np.cos(rpy[..., 1] / 2), np.sin(rpy[..., 1] / 2)
    cy, sy = np.cos(rpy[..., 2] / 2), np.sin(rpy[..., 2] / 2)
    return np.stack(
        [
            cr * cp * cy + sr * sp * sy,
            sr * cp * cy - cr * sp * sy,
            cr * sp * cy + sr * cp * sy,
            cr * cp * sy - sr * sp * cy,
        ],
        axis=-1,
    )


def step_rotation_vectors(quat: np.ndarray) -> np.ndarray:
    """(n, 4) orientations (w, x, y, z) -> (n-1, 3) rotation vectors [rad] from each to the next, in the body frame
    (the shorter way round)."""
    a, b = quat[:-1], quat[1:]
    aw, av = a[:, 0], -a[:, 1:]  # conjugate of a
    bw, bv = b[:, 0], b[:, 1:]
    w = aw * bw - np.sum(av * bv, axis=1)
    v = aw[:, None] * bv + bw[:, None] * av + np.cross(av, bv)
    v = np.where(w[:, None] < 0, -v, v)
    s = np.linalg.norm(v, axis=1)
    angle = 2 * np.arctan2(s, np.abs(w))
    return v * np.divide(angle, s, out=np.zeros_like(s), where=s > 0)[:, None]


def wrap_angle(a: float | np.ndarray) -> float | np.ndarray:
    """Angle(s) [rad] wrapped to [-pi, pi)."""
    return (a + math.pi) % (2 * math.pi) - math.pi


def quat_from_axes(x: np.ndarray, y: np.ndarray, z: np.ndarray) -> np.ndarray:
    """Unit quaternion (w, x, y, z) of the rotation whose columns are the body axes x, y, z (in the parent frame)."""
    return quat_from_mat(np.column_stack([x, y, z]))


def mat_from_rotation_vector(v: np.ndarray) -> np.ndarray:
    """Rotation matrix exp([v]x) of a rotation vector ``v`` [rad] (axis times angle)."""
    q = np.zeros(4)
    mujoco.mju_axisAngle2Quat(q, v / max(np.linalg.norm(v), 1e-300), float(np.linalg.norm(v)))
    return mat_from_quat(q)


def angle_between_quats(q_a: np.ndarray, q_b: np.ndarray) -> float:
    """Angle [rad] of the rotation between two orientations (w, x, y, z; need not be normalised)."""
    c = abs(float(np.dot(q_a, q_b)) / (np.linalg.norm(q_a) * np.linalg.norm(q_b)))
    return 2.0 * math.acos(min(1.0, c))
