"""The set-valued friction step: stiction, exact sliding, one definition for numpy and CasADi."""

import math

import casadi as ca
import numpy as np
import pytest

from tribology import CASADI, MATH, NUMPY, CoulombViscous, friction_step

P = {"J": 6e-4, "Dc": 0.1, "Dv": 0.005}


@pytest.mark.parametrize("tau", [0.0, 0.05, 0.0999, -0.0999])
def test_stays_stuck_below_breakaway(tau):
    v = 0.0
    for _ in range(1000):
        v = friction_step(v, tau, 0.002, P["J"], P["Dv"], P["Dc"], P["Dc"], MATH)
    assert v == 0.0


def test_breaks_away_above_breakaway():
    v = friction_step(0.0, 0.1001, 0.002, P["J"], P["Dv"], P["Dc"], P["Dc"], MATH)
    assert v > 0


def test_sliding_matches_analytic_solution():
    """Constant torque from rest: v(t) = (tau - Dc)/Dv * (1 - exp(-t Dv / J))."""
    tau, h, n = 0.2, 0.002, 500
    v = 0.0
    for _ in range(n):
        v = friction_step(v, tau, h, P["J"], P["Dv"], P["Dc"], P["Dc"], MATH)
    t = n * h
    exact = (tau - P["Dc"]) / P["Dv"] * (1 - math.exp(-t * P["Dv"] / P["J"]))
    assert v == pytest.approx(exact, rel=1e-12)


def test_coasting_stops_exactly_and_stays():
    """Released at 5 rad/s with no torque the wheel stops in finite time and stays at rest."""
    v, h, stopped_at = 5.0, 0.002, None
    for k in range(2000):
        v = friction_step(v, 0.0, h, P["J"], P["Dv"], P["Dc"], P["Dc"], MATH)
        if v == 0.0 and stopped_at is None:
            stopped_at = k
    assert v == 0.0 and stopped_at is not None
    # analytic stopping time: t = J/Dv * ln(1 + Dv*v0/Dc)
    t_stop = P["J"] / P["Dv"] * math.log(1 + P["Dv"] * 5.0 / P["Dc"])
    assert abs((stopped_at + 1) * h - t_stop) <= h


def test_numpy_math_and_casadi_agree():
    model = CoulombViscous()
    v = np.array([0.0, 0.0, 3.0, -3.0, 0.01])
    tau = np.array([0.05, 0.15, -0.2, 0.0, -0.3])
    out_np = model.step(P, v, 0.0, tau, 0.002, xp=NUMPY)
    out_math = [model.step(P, float(a), 0.0, float(b), 0.002, xp=MATH) for a, b in zip(v, tau)]
    vs, ts = ca.SX.sym("v"), ca.SX.sym("tau")
    f = ca.Function("f", [vs, ts], [model.step(P, vs, 0.0, ts, 0.002, xp=CASADI)])
    out_ca = [float(f(a, b)) for a, b in zip(v, tau)]
    np.testing.assert_allclose(out_np, out_math, rtol=1e-12, atol=1e-15)
    np.testing.assert_allclose(out_np, out_ca, rtol=1e-12, atol=1e-15)


def test_parameter_bounds_are_enforced():
    with pytest.raises(ValueError, match="Dc"):
        CoulombViscous.check({"J": 6e-4, "Dc": -0.1, "Dv": 0.005})
    with pytest.raises(ValueError, match="needs parameters"):
        CoulombViscous.check({"J": 6e-4})


def test_scalar_backend_accepts_numpy_scalars():
    v = friction_step(np.float64(2.0), np.float64(0.0), 0.002, P["J"], P["Dv"], P["Dc"], P["Dc"], MATH)
    assert 0.0 < v < 2.0
