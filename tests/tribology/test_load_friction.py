"""Load-dependent friction F = Dc + Kl*|tau|: breakaway, steady sliding, backends, the nominal limit, the MJCF row."""

import casadi as ca
import numpy as np
import pytest

from tribology import (
    CASADI,
    EFFECT_NAMES,
    MATH,
    NUMPY,
    BenchSimulator,
    ComposedModel,
    CoulombViscous,
    Deadzone,
    LoadFriction,
    RotorModel,
    SensorSpec,
    effect_by_name,
)

P = {"J": 6e-4, "Dc": 0.1, "Dv": 0.005}
KL = 0.3
MODEL = ComposedModel([LoadFriction()])
CLEAN = SensorSpec(qd_noise=0.0, tau_noise=0.0)


def _close(record_property, key: str, value: float, expected: float, tol: float, rel: bool = True) -> None:
    """``value`` within ``tol`` of ``expected`` (relative unless ``rel`` is False), the error recorded as ``key``."""
    error = abs(value / expected - 1.0) if rel else abs(value - expected)
    record_property(f"{key}_error", float(error))
    assert error <= tol, (key, value, expected, error, tol)


def _sim(model, params, tau_cmd, seed=0):
    return BenchSimulator(model, params, sensor=CLEAN).simulate(np.asarray(tau_cmd, float), seed)


def test_registered():
    assert EFFECT_NAMES[-1] == "load_dependent_friction"
    e = effect_by_name("load_dependent_friction")
    assert isinstance(e, LoadFriction) and e.load_dependent
    kl = e.parameters[0]
    assert (kl.name, kl.units, kl.lower, kl.upper, kl.scale) == ("Kl", "1", 0.0, 0.9, 0.1)
    assert e.null(P) == {"Kl": 0.0}


@pytest.mark.parametrize("sign", [1.0, -1.0])
def test_breakaway_on_slow_ramp(sign, record_property):
    """A 0.05 N m/s ramp from rest: the wheel starts moving at Dc/(1 - Kl), not at Dc."""
    p = {**P, "Kl": KL}
    t = np.arange(0.0, 4.0, 0.002)
    tr = _sim(MODEL, p, sign * 0.05 * t)
    k = int(np.argmax(np.abs(tr.qd_true) > 0))
    assert k > 0
    expected = P["Dc"] / (1 - KL)
    # the command acting over the first move: measured 4.3e-5 N m off (2026-12-25); tolerance 4.7x
    _close(record_property, "breakaway", abs(tr.tau_cmd[k - 1]), expected, 2e-4, rel=False)
    assert MODEL.breakaway(p) == pytest.approx((expected, expected), rel=1e-12)


@pytest.mark.parametrize("tau", [0.25, 0.4, -0.3])
def test_steady_sliding_velocity(tau, record_property):
    """Under a held torque the wheel settles at v = (|tau|*(1 - Kl) - Dc)/Dv, on the friction_torque curve."""
    p = {**P, "Kl": KL}
    tr = _sim(MODEL, p, np.full(1500, tau))  # 3 s, 25 time constants J/Dv
    expected = np.sign(tau) * (abs(tau) * (1 - KL) - P["Dc"]) / P["Dv"]
    # after 25 time constants the transient left is e^-25: measured 1.4e-11 (velocity), 6.0e-12..9.0e-12 (torque)
    _close(record_property, "velocity", tr.qd_true[-1], expected, 5e-11)
    # the steady sliding curve (Dc + Dv*|v|)/(1 - Kl)*sign(v) gives back the held torque
    _close(record_property, "held_torque", float(MODEL.friction_torque(p, tr.qd_true[-1])), tau, 3e-11)
    v = np.array([-2.0, -0.5, 0.0, 0.5, 2.0])
    np.testing.assert_allclose(
        MODEL.friction_torque(p, v), (P["Dc"] + P["Dv"] * np.abs(v)) / (1 - KL) * np.sign(v), rtol=1e-14
    )


def test_friction_acts_on_the_torque_after_the_dead_band():
    """With a dead band of width w the transmitted torque is |tau_cmd| - w: breakaway at w + Dc/(1 - Kl)."""
    m = ComposedModel([Deadzone(), LoadFriction()])
    p = {**P, "Kl": KL, "width": 0.02}
    below, above = 0.02 + P["Dc"] / (1 - KL) - 1e-4, 0.02 + P["Dc"] / (1 - KL) + 1e-4
    assert m.step(p, 0.0, 0.0, m.applied_torque(p, below), 0.002, xp=MATH) == 0.0
    assert m.step(p, 0.0, 0.0, m.applied_torque(p, above), 0.002, xp=MATH) > 0.0


def test_numpy_math_and_casadi_agree(record_property):
    """Sticking, breaking away, driving and braking (the torque opposing the motion): one step, three backends."""
    p = {**P, "Kl": KL}
    v = np.array([0.0, 0.0, 0.0, 3.0, 3.0, -3.0, 0.05, -0.05])
    tau = np.array([0.12, 0.16, -0.2, 0.3, -0.3, 0.1, -0.4, 0.0])
    out_np = MODEL.step(p, v, 0.0, tau, 0.002, xp=NUMPY)
    out_math = [MODEL.step(p, float(a), 0.0, float(b), 0.002, xp=MATH) for a, b in zip(v, tau)]
    vs, ts, kl = ca.SX.sym("v"), ca.SX.sym("tau"), ca.SX.sym("Kl")
    f = ca.Function("f", [vs, ts, kl], [MODEL.step({**P, "Kl": kl}, vs, 0.0, ts, 0.002, xp=CASADI)])
    out_ca = [float(f(a, b, KL)) for a, b in zip(v, tau)]
    np.testing.assert_allclose(out_np, out_math, rtol=1e-12, atol=1e-15)
    np.testing.assert_allclose(out_np, out_ca, rtol=1e-12, atol=1e-15)
    assert out_np[0] == 0.0 and out_np[1] > 0.0  # 0.12 < Dc/(1 - Kl) = 0.143 < 0.16
    # braking at -0.3 N m removes (1 + Kl)*0.3 of drive, driving at +0.3 adds only (1 - Kl)*0.3
    base = MODEL.step({**p, "Kl": 0.0}, 3.0, 0.0, 0.0, 0.002, xp=MATH)
    ratio = (1 + KL) / (1 - KL) * (out_np[3] - base)
    _close(record_property, "braking_ratio", base - out_np[4], ratio, 1e-12)  # exact (measured 0)


def test_kl_zero_is_coulomb_viscous_exactly():
    t = np.arange(0.0, 6.0, 0.002)
    tau = 0.25 * np.sin(2 * np.pi * 0.5 * t) + 0.05 * np.sin(2 * np.pi * 3.1 * t)
    a = _sim(MODEL, {**P, "Kl": 0.0}, tau, seed=3)
    b = _sim(CoulombViscous(), P, tau, seed=3)
    assert np.any(a.qd_true != 0)
    np.testing.assert_array_equal(a.qd_true, b.qd_true)
    np.testing.assert_array_equal(a.q, b.q)
    v = np.linspace(-3, 3, 13)
    np.testing.assert_array_equal(MODEL.friction_torque({**P, "Kl": 0.0}, v), CoulombViscous().friction_torque(P, v))
    assert MODEL.breakaway({**P, "Kl": 0.0}) == CoulombViscous().breakaway(P)


def test_models_without_the_torque_keyword_keep_working():
    class Legacy(RotorModel):
        parameters = CoulombViscous.parameters

        def dry_friction(self, p, v, q, t, temp, xp):
            return p["Dc"], p["Dc"]

    m = Legacy()
    assert m.step(P, 1.0, 0.0, 0.3, 0.002, xp=MATH) == CoulombViscous().step(P, 1.0, 0.0, 0.3, 0.002, xp=MATH)
    assert m.breakaway(P) == (0.1, 0.1)
    assert float(m.friction_torque(P, 1.0)) == pytest.approx(0.105)


def test_mjcf_row_is_not_native_and_its_approximation_drives_like_the_model(record_property):
    """No MuJoCo element scales friction with torque; gear x (1 - Kl) is exact while the torque drives."""
    from model_gen import EFFECTS, MappingError, RobotParams, apply_model, build_bench_spec, wheel_own_inertia
    from model_gen.mjcf_mapping import Target
    from model_gen.replay import replay_torque

    row = EFFECTS["load_dependent_friction"]
    assert not row.native and row.params == ("Kl",)
    values = {"J": 6e-4, "Dc": 0.1, "Dv": 0.05, "Kl": KL}

    def target():
        spec = build_bench_spec(RobotParams())
        return Target(spec, "wheel_0", "wheel_0_motor", 0.002, wheel_own_inertia(spec), values["J"])

    with pytest.raises(MappingError, match="no native MuJoCo element"):
        apply_model("coulomb_viscous+load_dependent_friction", target(), values)
    t = target()
    notes = apply_model("coulomb_viscous+load_dependent_friction", t, values, approximate=True)
    assert notes[-1].startswith("APPROXIMATION (load_dependent_friction)")
    assert t.spec.actuator("wheel_0_motor").gear[0] == pytest.approx(1 - KL)
    m = t.spec.compile()
    tt = np.arange(0.0, 4.0, 0.002)
    p = MODEL.nominal(**values)
    for v in (1.0, -1.5):
        tau = float(MODEL.friction_torque(p, v))  # the torque that slides the tribology model at v
        _close(
            record_property,
            f"replay_{v:+g}",
            replay_torque(m, tt, np.full(tt.size, tau), 0.0, v).qd[-1],
            v,
            1e-9,  # the approximation holds the speed exactly (measured 0)
            rel=False,
        )
