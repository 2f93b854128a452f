"""The voltage-driven DC motor effect: steady speed, back-EMF as damping, conversion after the command path."""

from __future__ import annotations

import numpy as np
import pytest

from tribology import CASADI, BenchSimulator, ComposedModel, DCMotor, Deadzone, Latency, LuGre, SensorSpec
from tribology.dc_motor import steady_speed

GEAR_MOTOR = dict(J=2e-3, Dc=0.03, Dv=0.002, kt=0.3, R=3.0)  # small 12 V gear motor, output shaft
QDD = dict(J=0.02, Dc=0.1, Dv=0.01, kt=1.2, R=0.4)  # quasi-direct drive


def _close(record_property, key: str, value: float, expected: float, tol: float, rel: bool = True) -> None:
    """``value`` within ``tol`` of ``expected`` (relative unless ``rel`` is False), the error recorded as ``key``."""
    error = abs(value / expected - 1.0) if rel else abs(value - expected)
    record_property(f"{key}_error", float(error))
    assert error <= tol, (key, value, expected, error, tol)


def _final_speed(model, params, volts, seconds=3.0, rate=500.0):
    sim = BenchSimulator(model, params, sensor=SensorSpec(rate_hz=rate, qd_noise=0.0))
    return float(sim.simulate(np.full(int(seconds * rate), volts)).qd_true[-1])


@pytest.mark.parametrize("params", [GEAR_MOTOR, QDD], ids=["gear_motor", "qdd"])
@pytest.mark.parametrize("volts", [1.5, 6.0, 12.0, -9.0])
def test_steady_speed_under_constant_voltage(params, volts, record_property):
    """(V*kt/R - Dc)/(Dv + kt^2/R), at round-off: the implicit viscous step holds the steady speed exactly."""
    expected = steady_speed(params, volts)
    kt, R = params["kt"], params["R"]
    assert expected == pytest.approx(np.sign(volts) * (abs(volts) * kt / R - params["Dc"]) / (params["Dv"] + kt**2 / R))
    speed = _final_speed(ComposedModel([DCMotor()]), params, volts)
    _close(record_property, "speed", speed, expected, 1e-9)  # measured <= 6.7e-14 (round-off)


def test_below_breakaway_the_motor_stays_at_rest():
    volts = 0.9 * GEAR_MOTOR["Dc"] * GEAR_MOTOR["R"] / GEAR_MOTOR["kt"]
    assert _final_speed(ComposedModel([DCMotor()]), GEAR_MOTOR, volts, seconds=1.0) == 0.0


def test_back_emf_is_damping_added_to_dv():
    m = ComposedModel([DCMotor()])
    p = m.nominal()
    assert m.viscous(p) == pytest.approx(p["Dv"] + p["kt"] ** 2 / p["R"])
    assert ComposedModel([Deadzone()]).viscous({"Dv": 0.005, "width": 0.1}) == 0.005  # other models unchanged
    assert m.applied_torque(p, 6.0) == pytest.approx(p["kt"] / p["R"] * 6.0)
    # the friction curve (torque kt/R*V needed to hold a speed) includes the back-EMF
    assert m.friction_torque(p, 10.0) == pytest.approx(p["Dc"] + (p["Dv"] + p["kt"] ** 2 / p["R"]) * 10.0)


@pytest.mark.parametrize("order", ["motor_first", "motor_last"])
def test_dead_band_acts_on_the_voltage_in_any_order(order, record_property):
    """The conversion volts -> torque runs after every command-path effect: a dead band is in volts."""
    effects = [DCMotor(), Deadzone()] if order == "motor_first" else [Deadzone(), DCMotor()]
    m = ComposedModel(effects)
    p = dict(GEAR_MOTOR, width=0.5)
    assert m.applied_torque(p, 6.0) == pytest.approx(GEAR_MOTOR["kt"] / GEAR_MOTOR["R"] * 5.5)
    _close(record_property, "speed", _final_speed(m, p, 6.0), steady_speed(GEAR_MOTOR, 5.5), 1e-9)  # 1.7e-14


@pytest.mark.parametrize("order", ["motor_first", "motor_last"])
def test_latency_delays_the_voltage(order, record_property):
    effects = [DCMotor(), Latency()] if order == "motor_first" else [Latency(), DCMotor()]
    m = ComposedModel(effects)
    p = dict(GEAR_MOTOR, delay=0.02)
    sim = BenchSimulator(m, p, sensor=SensorSpec(qd_noise=0.0))
    tr = sim.simulate(np.concatenate([np.zeros(50), np.full(200, 6.0)]))
    onset = tr.t[np.flatnonzero(tr.qd_true > 0)[0]]
    # the first sample that moves is the one after the delayed command acts (measured exactly one 2 ms sample)
    _close(record_property, "onset", onset, 0.1 + 0.02 + 0.002, 1e-9, rel=False)
    assert tr.tau_applied[-1] == pytest.approx(GEAR_MOTOR["kt"] / GEAR_MOTOR["R"] * 6.0)


def test_lugre_steps_include_the_back_emf(record_property):
    m = ComposedModel([LuGre(), DCMotor()])
    p = dict(GEAR_MOTOR, sigma0=50.0, Fs=0.04, vs=0.5)
    _close(record_property, "speed", _final_speed(m, p, 6.0), steady_speed(GEAR_MOTOR, 6.0), 1e-9)  # 9.3e-14


def test_symbolic_step_matches_numeric():
    import casadi as ca

    m = ComposedModel([DCMotor()])
    p = dict(GEAR_MOTOR)
    kt = ca.SX.sym("kt")
    ps = dict(p, kt=kt)
    v_sym = m.step(ps, 5.0, 0.0, m.applied_torque(ps, 6.0, CASADI), 0.002, xp=CASADI)
    v_num = m.step(p, 5.0, 0.0, m.applied_torque(p, 6.0), 0.002)
    assert float(ca.Function("f", [kt], [v_sym])(p["kt"])) == pytest.approx(float(v_num), rel=1e-12)


def test_parameters_and_bounds():
    m = ComposedModel([DCMotor()])
    assert m.name == "coulomb_viscous+dc_motor"
    assert m.parameter_names() == ("J", "Dc", "Dv", "kt", "R")
    assert m.parameter("kt").units == "N m/A" and m.parameter("R").units == "ohm"
    for values in (GEAR_MOTOR, QDD, dict(GEAR_MOTOR, kt=0.02, R=40.0)):  # N20-size motor too
        m.check(values)
    with pytest.raises(ValueError, match="kt"):
        m.check(dict(GEAR_MOTOR, kt=50.0))
