"""Reference bench simulator: physics and RobStride-05-like sampling."""

import math

import numpy as np
import pytest

from tribology import BenchSimulator, CoulombViscous, SensorSpec
from tribology.simulator import quantize

P = {"J": 6e-4, "Dc": 0.1, "Dv": 0.005}


def test_quantization_grid_is_16_bit():
    s = SensorSpec()
    assert s.q_step == pytest.approx(8 * math.pi / 65535)
    x = np.linspace(-49.9, 49.9, 1001)
    qx = quantize(x, 50.0)
    assert np.max(np.abs(qx - x)) <= 100.0 / 65535 / 2 + 1e-12
    assert quantize(80.0, 50.0) == pytest.approx(50.0)  # saturates at full scale


def _close(record_property, key: str, value: float, expected: float, tol: float, rel: bool = True) -> None:
    """``value`` within ``tol`` of ``expected`` (relative unless ``rel`` is False), the error recorded as ``key``."""
    error = abs(value / expected - 1.0) if rel else abs(value - expected)
    record_property(f"{key}_error", float(error))
    assert error <= tol, (key, value, expected, error, tol)


def test_breakaway_at_coulomb_torque_and_steady_speed(record_property):
    sim = BenchSimulator(CoulombViscous(), P, sensor=SensorSpec(qd_noise=0.0, tau_noise=0.0))
    ramp = np.linspace(0.0, 0.2, 1000)  # 2 s at 500 Hz, 0.1 N m/s
    tr = sim.simulate(ramp)
    first = int(np.argmax(tr.qd_true > 0))
    _close(record_property, "breakaway", tr.tau_cmd[first - 1], P["Dc"], 4e-4, rel=False)  # measured 1.0e-4 N m; 4x
    assert np.all(tr.qd_true[: first - 1] == 0.0)
    hold = np.full(3000, 0.15)  # 6 s: >> J/Dv = 0.12 s
    tr = sim.simulate(hold)
    _close(record_property, "speed", tr.qd_true[-1], (0.15 - P["Dc"]) / P["Dv"], 1e-9)  # round-off: 1.2e-13


def test_sampling_rate_noise_and_position_integral(rng, record_property):
    sim = BenchSimulator(CoulombViscous(), P, sensor=SensorSpec(qd_noise=0.04))
    tr = sim.simulate(np.full(2500, 0.15), rng)
    assert np.allclose(np.diff(tr.t), 0.002)
    noise = tr.qd - tr.qd_true
    _close(record_property, "noise_std", np.std(noise), 0.04, 0.01)  # measured 2.4e-3 relative (seed 0); 4.2x
    # q is the integral of qd (trapezoid of the true velocity, within quantisation)
    q_int = np.concatenate([[0.0], np.cumsum(0.5 * (tr.qd_true[1:] + tr.qd_true[:-1]) * 0.002)])
    _close(record_property, "angle_integral", np.max(np.abs(tr.q - q_int)), 0.0, 8e-4, rel=False)  # 2.2e-4 rad


def test_stepwise_api_matches_batch():
    a = BenchSimulator(CoulombViscous(), P, sensor=SensorSpec(qd_noise=0.0, tau_noise=0.0))
    tau = np.concatenate([np.linspace(0, 0.2, 500), np.zeros(200)])
    batch = a.simulate(tau)
    b = BenchSimulator(CoulombViscous(), P)
    qd = []
    for u in tau:
        qd.append(b.qd)
        b.command(u)
        b.advance(0.002)
    np.testing.assert_allclose(batch.qd_true, qd, rtol=0, atol=1e-12)


def test_invalid_parameters_rejected():
    with pytest.raises(ValueError, match="J"):
        BenchSimulator(CoulombViscous(), {"J": 0.0, "Dc": 0.1, "Dv": 0.005})
