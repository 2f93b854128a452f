"""The independent servo + pendulum generator: its physics against closed forms, its log read by the real reader."""

from __future__ import annotations

import ast
import math
from pathlib import Path

import numpy as np
import pytest
from scipy.optimize import brentq
from scipy.special import ellipk

from sysid.experiment import independent_servo as ind
from sysid.experiment.independent_servo import FAMILIES, TRAJECTORIES, Pendulum, simulate, write_independent_servo_log
from sysid.recording.load import load_recordings

FREE = TRAJECTORIES["nothing"]  # torque off throughout: the bridge is open, the arm swings freely
TRUTH = {"kt": 1.6, "R": 2.0, "J": 0.005, "Dc": 0.05, "Dv": 0.01}


def _crossings(t: np.ndarray, q: np.ndarray) -> np.ndarray:
    """Times [s] where q falls through zero (linear between samples)."""
    k = np.flatnonzero((q[:-1] > 0.0) & (q[1:] <= 0.0))
    return t[k] + q[k] / (q[k] - q[k + 1]) * (t[k + 1] - t[k])


def test_generator_imports_nothing_of_the_fit_or_the_emulator():
    tree = ast.parse(Path(ind.__file__).read_text())
    names = {a.name for n in ast.walk(tree) if isinstance(n, ast.Import) for a in n.names}
    names |= {n.module for n in ast.walk(tree) if isinstance(n, ast.ImportFrom)}
    assert names <= {"__future__", "json", "math", "collections.abc", "dataclasses", "pathlib", "typing", "numpy"}


SLOW = pytest.mark.slow


# period relative error measured 1.6e-10, 2.9e-10, 1.35e-10 (2026-12-25; RK4 at 0.1 ms); tolerances about 4x
@pytest.mark.parametrize(
    "amplitude, tol", [pytest.param(0.05, 6e-10, marks=SLOW), (1.0, 1.2e-9), pytest.param(2.5, 5e-10, marks=SLOW)]
)  # rad
def test_a_free_frictionless_swing_has_the_pendulums_exact_period(amplitude, tol, record_property):
    """T = 4*sqrt(I/(m g l))*K(sin^2(a/2)) (complete elliptic integral of the first kind), at any amplitude a."""
    p = Pendulum(Dc=0.0, Dv=0.0)
    tr = simulate(p, FAMILIES["mx64"], 32.0, FREE, 4.0, q0=amplitude)
    period = float(np.mean(np.diff(_crossings(tr.t, tr.q))))
    exact = 4.0 * math.sqrt(p.inertia / p.mgl) * ellipk(math.sin(amplitude / 2.0) ** 2)
    energy = 0.5 * p.inertia * tr.w**2 + p.mgl * (1.0 - np.cos(tr.q))
    record_property("period_relative_error", abs(period / exact - 1.0))
    record_property("energy_drift_relative", float(np.ptp(energy) / energy[0]))
    assert period == pytest.approx(exact, rel=tol)
    assert np.ptp(energy) < 1e-12 * energy[0]  # RK4 at 0.1 ms conserves it to round-off (measured <= 1.2e-13)


@SLOW
def test_viscous_friction_takes_the_energy_it_dissipates(record_property):
    """dE/dt = -Dv*w^2 with the bridge open (no back-EMF): the energy lost equals the integral of Dv*w^2, and
    small swings decay as exp(-Dv*t/(2*I))."""
    p = Pendulum(Dc=0.0, Dv=0.004)
    tr = simulate(p, FAMILIES["mx64"], 32.0, FREE, 4.0, q0=0.05)
    energy = 0.5 * p.inertia * tr.w**2 + p.mgl * (1.0 - np.cos(tr.q))
    dissipated = np.concatenate([[0.0], np.cumsum(0.5 * (tr.w[1:] ** 2 + tr.w[:-1] ** 2) * np.diff(tr.t))]) * p.Dv
    assert np.all(np.diff(energy) <= 1e-12)
    record_property("dissipated_relative_error", abs((energy[0] - energy[-1]) / dissipated[-1] - 1.0))
    assert energy[0] - energy[-1] == pytest.approx(dissipated[-1], rel=3e-7)  # measured 7.1e-8 (2026-12-25); 4.2x
    peaks = [i for i in range(1, tr.q.size - 1) if tr.q[i - 1] < tr.q[i] >= tr.q[i + 1]]
    ratio = tr.q[peaks[-1]] / tr.q[peaks[0]]
    elapsed = tr.t[peaks[-1]] - tr.t[peaks[0]]
    record_property("decay_relative_error", abs(ratio / math.exp(-p.Dv * elapsed / (2.0 * p.inertia)) - 1.0))
    assert ratio == pytest.approx(math.exp(-p.Dv * elapsed / (2.0 * p.inertia)), rel=1.2e-4)  # measured 3.1e-5


@SLOW
def test_coulomb_friction_shrinks_a_small_swing_linearly_and_sticks_it_in_the_band(record_property):
    """Linearised (k = m g l), Coulomb friction takes 2*Dc/k off the amplitude each half swing; the arm stops
    at rest (speed exactly 0) inside the band |sin q| <= Dc/(m g l)."""
    p = Pendulum(Dc=0.004, Dv=0.0)
    tr = simulate(p, FAMILIES["mx64"], 32.0, FREE, 6.0, q0=0.05)
    q = tr.q
    turns = [i for i in range(1, q.size - 1) if abs(q[i]) > 0.003 and (q[i] - q[i - 1]) * (q[i + 1] - q[i]) < 0.0]
    amplitudes = np.abs(tr.q[turns])
    drops = -np.diff(amplitudes)
    record_property("drop_relative_error", float(np.max(np.abs(drops / (2.0 * p.Dc / p.mgl) - 1.0))))
    assert drops == pytest.approx(2.0 * p.Dc / p.mgl, rel=8e-4)  # worst drop measured 1.95e-4 (2026-12-25); 4.1x
    assert tr.w[-1] == 0.0 and np.all(tr.q[-200:] == tr.q[-1])
    assert abs(math.sin(tr.q[-1])) <= p.Dc / p.mgl


def _hold_band(p: Pendulum, kp: float, goal: float, dry: float, k_load: float = 0.0) -> tuple[float, float]:
    """Angles [rad] bounding where the servo can rest at ``goal``: |drive - m g l sin q| <= dry + k_load*|drive|,
    drive = kt/R * kp*error_gain*(goal - q)*supply (no saturation)."""
    fw = FAMILIES["mx64"]

    def drive(q: float) -> float:
        return p.kt / p.R * kp * fw.error_gain * (goal - q) * fw.supply

    def edge(side: float):
        return lambda q: drive(q) - p.mgl * math.sin(q) - side * (dry + k_load * abs(drive(q)))

    return brentq(edge(1.0), 0.0, goal), brentq(edge(-1.0), 0.0, goal + 0.2)


@SLOW
@pytest.mark.parametrize(
    "extra, dry, k_load",
    [({}, 0.05, 0.0), ({"Ds": 0.12, "ws": 0.3}, 0.12, 0.0), ({"Kl": 0.2}, 0.05, 0.2)],
    ids=["coulomb", "stribeck", "load"],
)
def test_the_position_loop_rests_where_the_friction_at_rest_holds_it(extra, dry, k_load, record_property):
    """A held goal (kp 4, 0.8 rad): the arm ends at rest, inside the closed-form band (static friction Dc, Ds,
    or Dc + Kl*|drive| for load-dependent friction) and below the frictionless equilibrium, as it is reached from
    below; without friction it settles at that equilibrium."""
    goal, kp = 0.8, 4.0
    p = Pendulum(Dc=dry if "Ds" not in extra else 0.05, extra=dict(extra))
    tr = simulate(p, FAMILIES["mx64"], kp, lambda t: (goal, True), 3.0)
    lo, hi = _hold_band(p, kp, goal, dry, k_load)
    eq, _ = _hold_band(p, kp, goal, 0.0)
    assert abs(tr.w[-1]) < 1e-6  # at rest (an overdamped approach to the band's edge ends there asymptotically)
    assert lo - 1e-6 <= tr.q[-1] <= hi + 1e-6 and tr.q[-1] < eq
    frictionless = simulate(Pendulum(Dc=0.0, Dv=0.01), FAMILIES["mx64"], kp, lambda t: (goal, True), 3.0)
    record_property("equilibrium_error", abs(frictionless.q[-1] - eq))
    assert frictionless.q[-1] == pytest.approx(eq, abs=3e-9)  # measured 7.5e-10 rad (2026-12-25); 4x


def test_the_firmware_duty_is_the_clipped_proportional_law():
    """duty = clip(kp*error_gain*(goal - q), -max_duty, max_duty) at each tick on the angle it reads."""
    fw = FAMILIES["xl330"]
    assert fw.error_gain == pytest.approx(0.0028773775, rel=1e-8)  # docs/servo-gains.md, BAM's XL330 constants
    p = Pendulum(kt=0.3867, R=4.017, J=1.814e-3, Dc=0.013, Dv=0.004, mass=0.49, length=0.1)  # BAM's XL330 rig
    tr = simulate(p, fw, 800.0, lambda t: (1.2 * (t >= 0.5), True), 1.5)  # a step of the goal at 0.5 s
    goal = 1.2 * (tr.t >= 0.5)
    assert tr.duty == pytest.approx(np.clip(800.0 * fw.error_gain * (goal - tr.q), -1.0, 1.0), abs=1e-12)
    assert np.max(np.abs(tr.duty)) == 1.0  # kp 800 saturates


def test_the_log_is_read_by_the_bam_reader_as_a_real_log_is(tmp_path):
    path = write_independent_servo_log(tmp_path / "log.json", {**TRUTH, "Kl": 0.1}, kp=32.0, duration=2.0, seed=3)
    rec = load_recordings(path)[0]
    assert rec.meta["input"] == "servo" and rec.meta["servo"] == {"family": "mx64", "kp": 32.0}
    assert rec.meta["generator"] == "sysid.experiment.independent_servo"
    assert rec.meta["effects"] == ["load_dependent_friction"] and rec.meta["truth"]["Kl"] == 0.1
    counts = rec.q / (2.0 * math.pi / 4096)
    assert np.allclose(counts, np.round(counts), atol=1e-6)  # whole encoder counts
    dt = np.diff(rec.t)
    assert 0.004 <= dt.min() and dt.max() <= 0.006 and rec.validate() == []
    assert rec.torque_enable[rec.t < 1.9].min() == 1.0  # lift_and_drop: torque on for the lift
    with pytest.raises(ValueError, match="unknown truth key"):
        write_independent_servo_log(tmp_path / "bad.json", {**TRUTH, "Dq": 1.0})
