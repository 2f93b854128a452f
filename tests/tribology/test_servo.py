"""Servo input: firmware duty, torque-off behaviour, the family table, the closed loop on a pendulum."""

from __future__ import annotations

import math

import numpy as np
import pytest

from tribology import CASADI, MATH, NUMPY, CoulombViscous
from tribology.rig import BenchRig
from tribology.servo import SERVO_FAMILIES, ServoInput, servo_family
from tribology.servo_bench import ServoBench

MOTOR = {"kt": 1.6, "R": 2.0}  # N m/A, ohm (BAM's MX starting values)
RIG = BenchRig("pendulum", mass=0.5, length=0.15)
FRICTION = dict(J=0.005, Dc=1e-4, Dv=1e-4)


def zero_crossing_period(t: np.ndarray, q: np.ndarray) -> float:
    """Mean period [s] between upward zero crossings (linear interpolation)."""
    z = np.flatnonzero((q[:-1] < 0) & (q[1:] >= 0))
    return float(np.mean(np.diff(t[z] - q[z] * (t[z + 1] - t[z]) / (q[z + 1] - q[z]))))


def test_duty_is_the_scaled_error_clipped_at_the_duty_limit():
    s = ServoInput("MX-64", kp=32.0)
    assert s.kp_duty == pytest.approx(0.158 * 32)
    assert s.duty(0.1, 0.0, 0.0) == pytest.approx(0.158 * 32 * 0.1)
    assert s.duty(1.0, 0.0, 0.0) == pytest.approx(0.9625)
    assert s.duty(-1.0, 0.0, 0.0) == pytest.approx(-0.9625)
    d = ServoInput("sts3215", kp=32.0, kd_duty=0.2)
    assert d.duty(0.05, 0.0, 0.5) == pytest.approx(0.166 * 32 * 0.05 - 0.2 * 0.5)
    assert s.voltage(0.1, 0.0, 0.0, 15.0, True) == pytest.approx(15.0 * 0.158 * 3.2)
    assert s.voltage(0.1, 0.0, 0.0, 15.0, False) == 0.0


def test_one_definition_serves_numpy_math_and_casadi():
    import casadi as ca

    s = ServoInput("xm430", kp=800.0, kd_duty=0.05)
    goal, q, qd = np.array([0.5, 0.01, -2.0]), np.array([0.0, 0.0, 0.0]), np.array([1.0, -1.0, 0.0])
    ref = [s.motor_torque(MOTOR, s.voltage(g, a, b, 12.0, True), b, True, MATH) for g, a, b in zip(goal, q, qd)]
    vec = s.motor_torque(MOTOR, s.voltage(goal, q, qd, 12.0, True, NUMPY), qd, True, NUMPY)
    x = ca.SX.sym("x", 3)
    f = ca.Function("f", [x], [s.motor_torque(MOTOR, s.voltage(x[0], x[1], x[2], 12.0, 1, CASADI), x[2], 1, CASADI)])
    sym = [float(f([g, a, b])) for g, a, b in zip(goal, q, qd)]
    assert vec == pytest.approx(ref) and sym == pytest.approx(ref)


def test_torque_off_coasts_or_brakes():
    kt, R = MOTOR["kt"], MOTOR["R"]
    coast, brake = ServoInput("mx64", 32.0), ServoInput("mx64", 32.0, torque_off="brake")
    assert coast.motor_torque(MOTOR, 0.0, 2.0, False) == 0.0  # bridge open: no current
    assert brake.motor_torque(MOTOR, 0.0, 2.0, False) == pytest.approx(-kt * kt / R * 2.0)  # shorted windings
    assert coast.motor_torque(MOTOR, 6.0, 2.0, True) == pytest.approx(kt / R * (6.0 - kt * 2.0))


def test_family_table_names_its_source_and_refuses_unknown_families():
    for fam in SERVO_FAMILIES.values():
        assert "BAM" in fam.source and 0.0 < fam.max_duty <= 1.0 and fam.error_gain > 0.0
    assert servo_family("MX_106").error_gain == 0.158
    with pytest.raises(ValueError, match="unknown servo family 'ax12'; known: mx64"):
        servo_family("ax12")


def _close(record_property, key: str, value: float, expected: float, tol: float, rel: bool = True) -> None:
    """``value`` within ``tol`` of ``expected`` (relative unless ``rel`` is False), the error recorded as ``key``."""
    error = abs(value / expected - 1.0) if rel else abs(value - expected)
    record_property(f"{key}_error", float(error))
    assert error <= tol, (key, value, expected, error, tol)


def bench(servo: ServoInput, friction=FRICTION) -> ServoBench:
    return ServoBench(CoulombViscous(), friction, MOTOR, servo, RIG, supply_voltage=15.0)


def test_p_loop_settles_at_the_error_gravity_predicts(record_property):
    servo, goal = ServoInput("mx64", kp=8.0), 0.6
    tr = bench(servo).run(lambda t: (goal, True), 2.0, rng=1, q0=0.0)
    stiffness = MOTOR["kt"] / MOTOR["R"] * servo.kp_duty * 15.0  # N m/rad of goal error
    q = goal  # solve stiffness*(goal - q) = m g l sin q by fixed-point iteration
    for _ in range(50):
        q = goal - RIG.gravity_moment * math.sin(q) / stiffness
    error = goal - float(np.mean(tr.q_true[tr.t > 1.5]))
    assert goal - q == pytest.approx(0.0263, abs=1e-4)  # 17 encoder counts
    # within one encoder count: 3.0x the 5.0e-4 rad measured (2026-12-25)
    _close(record_property, "settled_error", error, goal - q, 2 * math.pi / 4096, rel=False)
    assert np.std(tr.q_true[tr.t > 1.5]) < 2 * math.pi / 4096


def test_torque_disabled_arm_swings_freely_at_the_small_angle_period(record_property):
    tr = bench(ServoInput("mx64", kp=32.0)).run(lambda t: (0.0, False), 4.0, rng=2, q0=0.08)
    expected = RIG.small_angle_period(FRICTION["J"])
    _close(record_property, "period", zero_crossing_period(tr.t, tr.q_true), expected, 1.5e-3)  # measured 3.9e-4
    assert np.all(tr.volts == 0.0)


def test_a_braking_servo_damps_the_free_swing_by_the_back_emf(record_property):
    """Shorted windings: the swing envelope decays as exp(-c t / (2 I)), c = kt^2/R + Dv."""
    tr = bench(ServoInput("mx64", kp=32.0, torque_off="brake"), dict(J=0.005, Dc=0.0, Dv=1e-4)).run(
        lambda t: (0.0, False), 0.6, rng=3, q0=0.1
    )
    c, inertia = MOTOR["kt"] ** 2 / MOTOR["R"] + 1e-4, RIG.inertia + 0.005
    zeta = c / (2.0 * math.sqrt(RIG.gravity_moment * inertia))
    assert zeta > 1.0  # overdamped: the arm creeps down without swinging
    slow = -zeta * math.sqrt(RIG.gravity_moment / inertia) * (1.0 - math.sqrt(1.0 - 1.0 / zeta**2))
    k = (tr.t > 0.3) & (tr.q_true > 1e-3)
    rate = np.polyfit(tr.t[k], np.log(tr.q_true[k]), 1)[0]
    _close(record_property, "decay_rate", rate, slow, 4e-3)  # measured 1.03e-3 relative (2026-12-25); 3.9x
