"""Rolling on the ball: contact kept through handovers, roller-passing frequency in the normal force,
and inverse kinematics of a commanded ball velocity (virtual joint, low speed).

The torso's orientation is held by an external torque (a stand-in for the
balancing controller, which is not part of this issue); its position is free.
The wheels follow their rate commands with a PI loop on the torque motors.
"""

from __future__ import annotations

import math

import mujoco
import numpy as np
import pytest

from model_gen import RobotParams, build_robot_spec, wheel_rates_for_ball_velocity

P = RobotParams()
N = P.wheel.n_rollers


def _simulate(virtual: bool, rates, duration: float, settle: float = 0.3):
    m = build_robot_spec(P, virtual_joint=virtual).compile()
    d = mujoco.MjData(m)
    obj = mujoco.mjtObj
    torso = mujoco.mj_name2id(m, obj.mjOBJ_BODY, "torso")
    ball = mujoco.mj_name2id(m, obj.mjOBJ_BODY, "ball")
    jq = [m.jnt_qposadr[mujoco.mj_name2id(m, obj.mjOBJ_JOINT, f"wheel_{k}")] for k in range(3)]
    jv = [m.jnt_dofadr[mujoco.mj_name2id(m, obj.mjOBJ_JOINT, f"wheel_{k}")] for k in range(3)]
    act = [mujoco.mj_name2id(m, obj.mjOBJ_ACTUATOR, f"wheel_{k}_motor") for k in range(3)]
    roller_wheel = {mujoco.mj_name2id(m, obj.mjOBJ_GEOM, f"roller_{w}_{r}"): w for w in range(3) for r in range(N)}
    h = m.opt.timestep
    ns, n = int(settle / h), int(duration / h)
    force = np.zeros((n, 3))
    count = np.zeros((n, 3), int)
    q = np.zeros((n, 3))
    pos = np.zeros((n, 3))
    integ = np.zeros(3)
    f6, err = np.zeros(6), np.zeros(3)
    for k in range(ns + n):
        mujoco.mju_quat2Vel(err, d.xquat[torso], 1.0)
        d.xfrc_applied[torso, 3:] = -400.0 * err - 20.0 * d.cvel[torso][:3]
        ramp = min(1.0, k / ns)
        for i in range(3):
            e = ramp * rates[i] - d.qvel[jv[i]]
            integ[i] += e * h
            d.ctrl[act[i]] = np.clip(0.25 * e + 5.0 * integ[i], -5.5, 5.5)
        mujoco.mj_step(m, d)
        if k < ns:
            continue
        j = k - ns
        for c in range(d.ncon):
            con = d.contact[c]
            g = con.geom1 if con.geom1 in roller_wheel else con.geom2
            if g not in roller_wheel:
                continue
            mujoco.mj_contactForce(m, d, c, f6)
            if f6[0] > 0.0:
                count[j, roller_wheel[g]] += 1
                force[j, roller_wheel[g]] += f6[0]
        q[j] = d.qpos[jq]
        pos[j] = d.xipos[ball]
    return h, force, count, q, pos


@pytest.fixture(scope="module")
def spin():
    """All wheels at 2 pi rad/s: the ball spins about the vertical under the held torso."""
    return _simulate(False, [2 * math.pi] * 3, duration=1.25)


def test_contact_kept_through_every_handover(spin):
    h, force, count, q, _ = spin
    turned = np.abs(q[-1] - q[0])
    assert np.all(turned >= 2 * math.pi), f"wheels turned {turned / (2 * math.pi)} rev"
    assert count.min() >= 1, f"a wheel lost contact with the ball: min contacts per wheel {count.min(axis=0)}"
    assert np.all(force.min(axis=0) > 0.0)


def test_roller_passing_frequency_in_normal_force(spin, record_property):
    h, force, count, q, _ = spin
    f_wheel = np.abs(q[-1] - q[0]) / (2 * math.pi) / (h * (len(q) - 1))  # measured revolutions per second
    for w in range(3):
        x = force[:, w] - force[:, w].mean()
        amp = np.abs(np.fft.rfft(x * np.hanning(x.size)))
        f = np.fft.rfftfreq(x.size, h)
        f_pass = N * f_wheel[w]
        band = (f > 1.0) & (f < 4 * f_pass)
        peak = f[band][np.argmax(amp[band])]
        record_property(f"passing_frequency_error_bins_wheel_{w}", abs(peak - f_pass) / (f[1] - f[0]))
        # measured 0.024, 0.026, 0.022 of a bin (wheels 0-2) (2026-12-25); tolerance 3.9x the worst
        assert abs(peak - f_pass) <= 0.1 * (f[1] - f[0]), (w, peak, f_pass)
        at = amp[np.argmin(np.abs(f - f_pass))]
        assert at > 10.0 * np.median(amp[band]), (w, at, np.median(amp[band]))


def test_inverse_kinematics_gives_commanded_ball_velocity(record_property):
    v_cmd = np.array([0.10, 0.05])
    rates = wheel_rates_for_ball_velocity(P, *v_cmd)
    h, _, count, q, pos = _simulate(True, rates, duration=1.6)
    k = int(0.5 / h)
    v = (pos[-1, :2] - pos[-k, :2]) / (h * (k - 1))
    record_property("ball_velocity_rel_error", float(np.linalg.norm(v - v_cmd) / np.linalg.norm(v_cmd)))
    # measured rel 2.73e-2 (2026-12-25); tolerance 3.7x
    assert np.linalg.norm(v - v_cmd) <= 0.10 * np.linalg.norm(v_cmd), (v, v_cmd)
    assert count.min() >= 1
