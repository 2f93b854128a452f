"""The rotations module: scalar and array forms agree and conversions round-trip (radians, quaternions w, x, y, z)."""

from __future__ import annotations

import math

import numpy as np

from model_gen.rotations import (
    angle_between_quats,
    euler_zyx,
    euler_zyx_array,
    euler_zyx_from_quats,
    mat_from_quat,
    mat_from_rotation_vector,
    mats_from_quats,
    quat_from_mat,
    quats_from_euler_zyx,
    rot_from_euler_zyx,
    rot_z,
    step_rotation_vectors,
    wrap_angle,
)

RNG = np.random.default_rng(3)
RPY = np.column_stack([RNG.uniform(-3.0, 3.0, 50), RNG.uniform(-1.5, 1.5, 50), RNG.uniform(-3.0, 3.0, 50)])


def test_array_forms_agree_with_the_scalar_ones():
    quats = quats_from_euler_zyx(RPY)
    mats = mats_from_quats(quats)
    for rpy, q, R in zip(RPY, quats, mats):
        np.testing.assert_allclose(R, rot_from_euler_zyx(*rpy), atol=1e-12)
        np.testing.assert_allclose(R, mat_from_quat(q), atol=1e-12)
        np.testing.assert_allclose(euler_zyx_array(R), euler_zyx(R), atol=1e-12)
        assert min(np.abs(quat_from_mat(R) - q).max(), np.abs(quat_from_mat(R) + q).max()) < 1e-12


def test_euler_angles_round_trip_through_quaternions():
    quats = quats_from_euler_zyx(RPY)
    np.testing.assert_allclose(np.linalg.norm(quats, axis=1), 1.0, atol=1e-12)
    np.testing.assert_allclose(euler_zyx_from_quats(quats), RPY, atol=1e-12)
    np.testing.assert_allclose(euler_zyx_from_quats(2.0 * quats), RPY, atol=1e-12)  # normalised first


def test_a_yaw_of_a_quarter_turn_is_w_equal_z():
    np.testing.assert_allclose(quats_from_euler_zyx([0.0, 0.0, math.pi / 2]), [math.sqrt(0.5), 0, 0, math.sqrt(0.5)])


def test_step_rotation_vectors_are_in_the_body_frame_and_the_short_way():
    rates = np.array([0.3, -0.2, 0.5])  # rad per step, body frame
    quats = [np.array([1.0, 0.0, 0.0, 0.0])]
    for _ in range(5):
        R = mat_from_quat(quats[-1]) @ _exp(rates)
        q = quat_from_mat(R)
        quats.append(-q if q @ quats[-1] < 0 else q)
    quats = np.array(quats)
    quats[2] *= -1.0  # the same orientation, the other sign
    np.testing.assert_allclose(step_rotation_vectors(quats), np.tile(rates, (5, 1)), atol=1e-12)


def test_wrap_angle_takes_floats_and_arrays():
    assert wrap_angle(3 * math.pi / 2) == -math.pi / 2
    np.testing.assert_allclose(wrap_angle(np.array([0.0, 7.0, -4.0])), [0.0, 7.0 - 2 * math.pi, -4.0 + 2 * math.pi])


def _exp(v: np.ndarray) -> np.ndarray:
    """Rotation matrix of the rotation vector v [rad] (Rodrigues)."""
    angle = float(np.linalg.norm(v))
    k = v / angle
    K = np.array([[0, -k[2], k[1]], [k[2], 0, -k[0]], [-k[1], k[0], 0]])
    return np.eye(3) + math.sin(angle) * K + (1 - math.cos(angle)) * K @ K


def test_a_rotation_vector_about_z_is_rot_z_and_its_angle_is_its_norm():
    for angle in (-2.5, -0.3, 1e-9, 0.7, 3.0):
        R = mat_from_rotation_vector(np.array([0.0, 0.0, angle]))
        assert np.allclose(R, rot_z(angle), atol=1e-12)
        q = quat_from_mat(R)
        assert math.isclose(angle_between_quats(q, np.array([1.0, 0.0, 0.0, 0.0])), abs(angle), abs_tol=1e-7)
    assert np.allclose(mat_from_rotation_vector(np.zeros(3)), np.eye(3))


def test_the_angle_between_two_orientations_ignores_sign_and_scale():
    qa = quat_from_mat(rot_from_euler_zyx(0.2, -0.4, 1.1))
    qb = quat_from_mat(rot_from_euler_zyx(0.2, -0.4, 1.1) @ mat_from_rotation_vector(np.array([0.3, 0.0, 0.4])))
    assert math.isclose(angle_between_quats(qa, qb), 0.5, rel_tol=1e-9)
    assert math.isclose(angle_between_quats(-2.0 * qa, qb), 0.5, rel_tol=1e-9)
