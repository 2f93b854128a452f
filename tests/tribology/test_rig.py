"""The bench rig: inertia and gravity of a pendulum arm, and the bench simulator integrating them."""

from __future__ import annotations

import math

import numpy as np
import pytest

from tribology import BenchSimulator, ComposedModel, CoulombViscous, LoadFriction
from tribology.rig import GRAVITY, BenchRig

FREE = dict(J=0.005, Dc=0.0, Dv=1e-7)  # kg m^2, N m, N m s/rad: an almost frictionless rotor


def zero_crossing_period(t: np.ndarray, q: np.ndarray) -> float:
    """Mean period [s] between upward zero crossings (linear interpolation)."""
    z = np.flatnonzero((q[:-1] < 0) & (q[1:] >= 0))
    tz = t[z] - q[z] * (t[z + 1] - t[z]) / (q[z + 1] - q[z])
    return float(np.mean(np.diff(tz)))


def swing(rig: BenchRig, params: dict, q0: float, seconds: float, dt: float = 0.002):
    sim = BenchSimulator(CoulombViscous(), params, rig=rig)
    sim.reset(q0=q0)
    t, q = np.arange(int(seconds / dt)) * dt, np.empty(int(seconds / dt))
    for k in range(q.size):
        q[k] = sim.q
        sim.advance(dt)
    return t, q


def test_inertia_and_gravity_moment_of_a_point_mass_on_a_rod():
    rig = BenchRig("pendulum", mass=0.5, length=0.2, arm_mass=0.06, arm_inertia=1e-4, added_inertia=2e-4)
    assert rig.inertia == pytest.approx(0.5 * 0.04 + 0.06 * 0.04 / 3 + 3e-4)
    assert rig.gravity_moment == pytest.approx((0.5 + 0.03) * GRAVITY * 0.2)
    assert rig.torque(math.pi / 2) == pytest.approx(-rig.gravity_moment)  # arm horizontal, pulled back down
    assert rig.torque(0.0) == 0.0
    assert BenchRig(added_inertia=1e-3).torque(1.0) == 0.0  # the free wheel has no gravity torque


@pytest.mark.parametrize(
    "kwargs, needle",
    [
        (dict(kind="pendulum", mass=500.0, length=0.15), "in g or mm?"),
        (dict(kind="pendulum", mass=0.5), "positive length"),
        (dict(kind="wheel", mass=0.5), "use kind 'pendulum'"),
        (dict(kind="arm"), "expected one of"),
        (dict(kind="pendulum", mass=0.5, length=float("nan")), "expected a number"),
    ],
)
def test_implausible_rigs_are_refused(kwargs, needle):
    with pytest.raises(ValueError, match=None) as exc:
        BenchRig(**kwargs)
    assert needle in str(exc.value)


def test_json_round_trip_and_unknown_keys():
    rig = BenchRig("pendulum", mass=0.3, length=0.1, arm_mass=0.02)
    assert BenchRig.from_json(rig.to_json()) == rig
    with pytest.raises(ValueError, match="unknown key"):
        BenchRig.from_json({"kind": "pendulum", "mass": 0.3, "length": 0.1, "radius": 1})


def _close(record_property, key: str, value: float, expected: float, tol: float, rel: bool = True) -> None:
    """``value`` within ``tol`` of ``expected`` (relative unless ``rel`` is False), the error recorded as ``key``."""
    error = abs(value / expected - 1.0) if rel else abs(value - expected)
    record_property(f"{key}_error", float(error))
    assert error <= tol, (key, value, expected, error, tol)


def test_free_pendulum_swings_at_the_small_angle_period(record_property):
    rig = BenchRig("pendulum", mass=0.5, length=0.15)
    t, q = swing(rig, FREE, q0=0.05, seconds=4.0)
    expected = rig.small_angle_period(FREE["J"])  # 2 pi sqrt((J + m l^2)/(m g l))
    # measured 1.56e-4 (period) and 1.37e-5 (amplitude) relative (2026-12-25); tolerances 3.8x, 3.6x
    _close(record_property, "period", zero_crossing_period(t, q), expected, 6e-4)
    _close(record_property, "amplitude", np.max(np.abs(q[-500:])), 0.05, 5e-5)  # no energy gained or lost


def test_load_dependent_friction_sees_the_drive_torque_not_gravity():
    """With no motor torque, a Kl term adds nothing: the free swing is that of plain Coulomb friction."""
    rig = BenchRig("pendulum", mass=0.5, length=0.15)
    p = dict(J=0.005, Dc=0.002, Dv=1e-4)
    plain = BenchSimulator(CoulombViscous(), p, rig=rig)
    loaded = BenchSimulator(ComposedModel([LoadFriction()]), {**p, "Kl": 0.5}, rig=rig)
    for sim in (plain, loaded):
        sim.reset(q0=0.5)
        sim.advance(1.5)
    assert loaded.q == pytest.approx(plain.q, abs=1e-12)


def test_a_rig_out_of_range_is_a_one_line_ballbot_error_and_still_a_value_error():
    from tribology.errors import BallbotError

    with pytest.raises(BallbotError, match=r"rig length is 300 m, outside \[0, 5\] m \(in g or mm\?\)") as info:
        BenchRig(kind="pendulum", mass=0.5, length=300.0)
    assert isinstance(info.value, ValueError) and info.value.exit_code == 2
