"""The independent bench generator: its physics, time base, sampling and noise, checked against closed forms."""

from __future__ import annotations

import ast
import math
from pathlib import Path

import numpy as np
import pytest

from sysid.experiment import independent as ind
from sysid.experiment.independent import NoiseSpec, independent_recording, ramp_chirp, velocity_noise
from sysid.experiment.profiles import RampExperiment

RATE = 500.0
DT = 1.0 / RATE
TRUTH = {"J": 6e-4, "Dc": 0.1, "Dv": 0.005}
QUIET = NoiseSpec(std=0.0)
RAMP = RampExperiment(rate=0.1, peak=0.25, rest=1.0, lead=0.5).profile(RATE)  # 0.1 N m/s: 2e-4 N m per sample
FINE_STEP = 1.0 / 10000.0
# Tolerances: 3-5x the error measured on the same case (2026-12-25, `pytest -n 0 tests/sysid/experiment/
# test_independent.py --junitxml=F -o junit_family=legacy`, the recorded *_error properties); every case is seeded
# and deterministic. Round-off identities and quantisation bounds are left as they are.
BREAKAWAY_TOL = 3e-3  # N m (15 samples of the 0.1 N m/s ramp): measured 7.4e-4..9.9e-4 over the cases; 3.0-4.0x


def _step(tau: float = 0.3, before: int = 100, after: int = 150) -> np.ndarray:
    return np.concatenate([np.zeros(before), np.full(after, tau)])


def _breakaway_time(rec, tau: float = 0.3, truth=TRUTH) -> float:
    """Start of motion [s] from the first samples of a step response v = vinf*(1 - exp(-(t - tb)/T))."""
    T, vinf = truth["J"] / truth["Dv"], (tau - truth["Dc"]) / truth["Dv"]
    k = np.flatnonzero(rec.qd > 0.05)[:5]
    return float(np.mean(rec.t[k] + T * np.log1p(-rec.qd[k] / vinf)))


def _within(record_property, key: str, error: float, tol: float) -> None:
    """``error <= tol``, the error recorded as ``<key>_error``."""
    record_property(f"{key}_error", float(error))
    assert error <= tol, (key, error, tol)


def test_generator_imports_nothing_of_the_project_model():
    tree = ast.parse(Path(ind.__file__).read_text())
    names = {a.name for n in ast.walk(tree) if isinstance(n, ast.Import) for a in n.names}
    names |= {n.module for n in ast.walk(tree) if isinstance(n, ast.ImportFrom)}
    assert names <= {"__future__", "math", "collections.abc", "dataclasses", "numpy", "scipy"} | {
        "sysid.recording.base",
        "sysid.experiment.profiles",
    }


@pytest.mark.parametrize(
    "extra, pos, neg",
    [
        ({}, 0.1, 0.1),
        ({"Ds": 0.14, "ws": 0.05}, 0.14, 0.14),  # Stribeck: static friction Ds
        ({"Dc_pos": 0.08, "Dc_neg": 0.12}, 0.08, 0.12),
        ({"width": 0.02}, 0.12, 0.12),  # dead band: command must exceed Dc + width
        ({"Kl": 0.2}, 0.125, 0.125),  # load-dependent: tau = Dc + Kl*tau
    ],
)
def test_ramp_breaks_away_at_static_friction(extra, pos, neg, record_property):
    rec = independent_recording({**TRUTH, **extra}, RAMP, noise=QUIET)
    for sign, level in ((1.0, pos), (-1.0, neg)):
        k = int(np.flatnonzero(sign * rec.qd > 5e-3)[0])
        assert sign * rec.tau_cmd[k] >= level  # no motion below static friction
        _within(record_property, f"breakaway_{sign:+.0f}", sign * rec.tau_cmd[k] - level, BREAKAWAY_TOL)
        before = np.flatnonzero(np.abs(sign * rec.tau_cmd[:k] - level) < 0.02)
        assert np.ptp(rec.q[before]) == 0.0  # held exactly at rest until breakaway


def test_drifting_friction_breaks_away_at_its_current_level(record_property):
    rate = 0.004
    rec = independent_recording({**TRUTH, "Dc_rate": rate}, RAMP, noise=QUIET)
    for sign in (1.0, -1.0):
        k = int(np.flatnonzero(sign * rec.qd > 5e-3)[0])
        excess = sign * rec.tau_cmd[k] - (TRUTH["Dc"] + rate * rec.t[k])
        assert excess >= 0.0
        _within(record_property, f"breakaway_{sign:+.0f}", excess, BREAKAWAY_TOL)  # measured 8.9e-4 N m; 3.4x


THERMAL = {"Dc_temp": -0.002, "temp_tau": 8.0, "temp_gain": 100.0}  # -2 mN m/K; 9 K steady rise at 0.3 N m


def test_winding_temperature_is_the_exact_first_order_response():
    h, u = 1e-4, 0.3
    temps = ind.winding_temperature(np.full(50_000, u), np.full(50_000, h), 100.0, 8.0)
    t = np.arange(50_001) * h
    np.testing.assert_allclose(temps, 25.0 + 100.0 * u * u * -np.expm1(-t / 8.0), rtol=0.0, atol=1e-9)


def _heat_then_rest(truth):
    """0.2 s at rest, 20 s at 0.3 N m (sliding, heating), 10 s at 0 (the rotor stops, cooling); noise free."""
    cmd = np.concatenate([np.zeros(100), np.full(int(20 * RATE), 0.3), np.zeros(int(10 * RATE))])
    return independent_recording(truth, cmd, noise=QUIET)


def test_thermal_friction_logs_the_winding_temperature_and_follows_it(record_property):
    rec = _heat_then_rest({**TRUTH, **THERMAL})
    t, on, off = rec.t, rec.t[100], rec.t[100 + int(20 * RATE)]
    rise = THERMAL["temp_gain"] * rec.tau_cmd[100] ** 2  # the u16-quantised command heats
    heated = 25.0 - rise * np.expm1(-(np.clip(t, on, off) - on) / THERMAL["temp_tau"])
    expected = 25.0 + (heated - 25.0) * np.exp(-np.maximum(t - off, 0.0) / THERMAL["temp_tau"])
    assert np.max(np.abs(rec.temp_c - expected)) <= 0.05 + 1e-9  # logged in 0.1 degC steps
    assert np.ptp(rec.temp_c) > 8.0
    # sliding: v = (tau - Dc(T))/Dv less the inertial lag (J/Dv)*dv/dt, dv/dt = Dc_temp*dT/dt / (-Dv)
    k = (t > on + 2.0) & (t < off)
    T = expected[k]
    quasi = (rec.tau_cmd[100] - TRUTH["Dc"] - THERMAL["Dc_temp"] * (T - 25.0)) / TRUTH["Dv"]
    lag = -TRUTH["J"] / TRUTH["Dv"] * THERMAL["Dc_temp"] * (25.0 + rise - T) / THERMAL["temp_tau"] / TRUTH["Dv"]
    error = float(np.max(np.abs(rec.qd[k] - (quasi - lag))))
    record_property("thermal_velocity_error", error)
    assert error < 6e-3  # measured 1.4e-3 rad/s on this case (2026-12-25), 0.04 % of the 3.3 rad/s drift; 4.2x
    cold = independent_recording(TRUTH, rec.tau_cmd, noise=QUIET)
    np.testing.assert_array_equal(cold.temp_c, np.round((25.0 - 2.0 * np.expm1(-cold.t / 600.0)) * 10.0) / 10.0)


def _sliding(truth, tau: float = 0.3, seconds: float = 4.0):
    """Noise-free recording under a constant torque, cut to its steady last 3 s."""
    rec = independent_recording(truth, np.full(int(seconds * RATE), tau), noise=QUIET)
    keep = rec.t >= seconds - 3.0
    return rec.t[keep], rec.qd[keep], rec.q[keep]


def test_cogging_ripples_the_velocity_at_its_spatial_harmonic(record_property):
    amp, harmonic = 0.01, 6.0
    t, qd, q = _sliding({**TRUTH, "amplitude": amp, "harmonic": harmonic, "phase": 0.4})
    omega = harmonic * np.mean(qd)
    ripple = amp / math.hypot(TRUTH["Dv"], TRUTH["J"] * omega)
    _within(
        record_property, "ripple_std_relative", abs(np.std(qd) / (ripple / math.sqrt(2.0)) - 1.0), 1.5e-3
    )  # measured 3.7e-4
    phase = np.mean((qd - np.mean(qd)) * np.exp(-1j * (harmonic * q + 0.4)))  # ripple locked to the angle
    _within(record_property, "ripple_locked_relative", abs(abs(phase) / (ripple / 2.0) - 1.0), 2e-3)  # measured 4.9e-4


def test_friction_bump_slows_the_mean_velocity_by_its_arc_share(record_property):
    dF, q0, q1 = 0.02, 1.0, 2.5
    _, qd, _ = _sliding({**TRUTH, "bump_dF": dF, "bump_q0": q0, "bump_q1": q1})
    _, plain, _ = _sliding(TRUTH)
    drop = dF * (q1 - q0) / (2 * math.pi) / TRUTH["Dv"]
    _within(record_property, "drop_relative", abs((np.mean(plain) - np.mean(qd)) / drop - 1.0), 5e-4)  # measured 1.2e-4


def test_vibration_ripples_the_velocity_at_its_frequency(record_property):
    amp, hz = 0.005, 37.0
    t, qd, _ = _sliding({**TRUTH, "vib_amp": amp, "vib_hz": hz})
    w = 2 * math.pi * hz
    component = 2.0 * abs(np.mean((qd - np.mean(qd)) * np.exp(-1j * w * t)))
    _within(
        record_property,
        "component_relative",
        abs(component / (amp / math.hypot(TRUTH["Dv"], TRUTH["J"] * w)) - 1),
        2.5e-3,  # measured 6.5e-4
    )
    at_rest = independent_recording({**TRUTH, "vib_amp": 0.05, "vib_hz": hz}, np.zeros(1000), noise=QUIET)
    assert np.ptp(at_rest.q) == 0.0  # below static friction it cannot move the rotor


@pytest.mark.parametrize("seed", [0, 1, 2])
@pytest.mark.parametrize("tau, tol", [(0.3, 5e-4), (-0.22, 1e-3)])  # measured 1.27-1.36e-4 and 2.37-2.53e-4 (3 seeds)
def test_steady_velocity_under_constant_torque(seed, tau, tol, record_property):
    rec = independent_recording(TRUTH, _step(tau, 50, 1500), seed=seed, jitter=0.05 * seed)
    expected = (tau - math.copysign(TRUTH["Dc"], tau)) / TRUTH["Dv"]
    _within(record_property, "velocity_relative", abs(np.mean(rec.qd[-500:]) / expected - 1.0), tol)


# measured 6.2e-7 and 2.1e-5 s (0.01234 s is 123.4 fine steps); 0.03 and 0.05 s are whole samples: round-off
@pytest.mark.parametrize("delay, tol", [(0.0037, 2.5e-6), (0.01234, 8e-5), (0.03, 1e-12), (0.05, 1e-12)])
def test_latency_shifts_the_response_by_the_delay(delay, tol, record_property):
    base = independent_recording(TRUTH, _step(), noise=QUIET)
    late = independent_recording({**TRUTH, "delay": delay}, _step(), noise=QUIET)
    _within(record_property, "start", abs(_breakaway_time(base) - base.t[100]), 1e-6)  # measured 2.4e-7 s
    _within(record_property, "delay", abs(_breakaway_time(late) - _breakaway_time(base) - delay), tol)


@pytest.mark.parametrize("seed", [0, 3])
def test_sample_offset_shifts_states_by_one_row(seed):
    kw = {"seed": seed, "jitter": 0.1, "noise": NoiseSpec(kind="ar1", std=0.03, phi=0.6)}
    rec0 = independent_recording(TRUTH, RAMP, **kw)
    rec1 = independent_recording(TRUTH, RAMP, sample_offset=1, **kw)
    np.testing.assert_array_equal(rec1.t, rec0.t)
    np.testing.assert_array_equal(rec1.tau_cmd, rec0.tau_cmd)
    for name in ("q", "qd", "tau_meas", "temp_c"):
        np.testing.assert_array_equal(getattr(rec1, name)[:-1], getattr(rec0, name)[1:])
    assert rec1.meta["sample_offset"] == 1


def test_negative_sample_offset_lags_the_states():
    rec0 = independent_recording(TRUTH, RAMP, noise=QUIET)
    lag = independent_recording(TRUTH, RAMP, noise=QUIET, sample_offset=-1)
    np.testing.assert_allclose(lag.q[1:], rec0.q[:-1], atol=1e-9)
    np.testing.assert_allclose(lag.t, rec0.t, atol=1e-12)


# per phi: (std, lag-1, std of the first 2000 samples) measured 1.3e-3, 2.5e-3, 0.015 (phi 0); 2.3e-3, 1.5e-3,
# 1.8e-3 (0.5); 8.1e-4, 4.3e-4, 0.058 (0.9)
@pytest.mark.parametrize(
    "phi, tols", [(0.0, (5e-3, 0.01, 0.06)), (0.5, (9e-3, 6e-3, 7e-3)), (0.9, (3e-3, 1.5e-3, 0.2))]
)
def test_ar1_noise_has_its_autocorrelation_and_marginal_std(phi, tols, record_property):
    x = velocity_noise(NoiseSpec(kind="ar1", std=0.02, phi=phi), 400_000, RATE, np.random.default_rng(7))
    _within(record_property, "std_relative", abs(np.std(x) / 0.02 - 1.0), tols[0])
    _within(record_property, "lag1", abs(np.corrcoef(x[:-1], x[1:])[0, 1] - phi), tols[1])
    _within(record_property, "first_std_relative", abs(np.std(x[:2000]) / 0.02 - 1.0), tols[2])  # stationary at once


@pytest.mark.parametrize(
    "spec, lag1, tols",  # measured (std, lag-1): 6.4e-4, 4.1e-4 (ma); 7.9e-5, 4.0e-4 (lowpass 1); 2.2e-4 (order 2)
    [
        (NoiseSpec(kind="ma", std=0.01, m=4), 0.75, (2.5e-3, 1.5e-3)),
        (NoiseSpec(kind="lowpass", std=0.01, cutoff_hz=30.0), math.exp(-2 * math.pi * 30.0 / RATE), (3e-4, 1.5e-3)),
        (NoiseSpec(kind="lowpass", std=0.01, cutoff_hz=30.0, order=2), None, (8e-4, None)),
    ],
)
def test_filtered_noise_has_its_marginal_std(spec, lag1, tols, record_property):
    x = velocity_noise(spec, 400_000, RATE, np.random.default_rng(3))
    _within(record_property, "std_relative", abs(np.std(x) / 0.01 - 1.0), tols[0])
    if lag1 is not None:
        _within(record_property, "lag1", abs(np.corrcoef(x[:-1], x[1:])[0, 1] - lag1), tols[1])


# per seed (std, lag-1) measured 8.3e-3, 3.6e-3; 2.0e-3, 8.3e-4; 8.1e-3, 2.2e-3 (3-4x each)
@pytest.mark.parametrize("seed, tols", [(0, (0.03, 0.015)), (1, (8e-3, 3e-3)), (2, (0.03, 8e-3))])
def test_ar1_noise_in_a_recording_at_rest(seed, tols, record_property):
    rec = independent_recording(TRUTH, np.zeros(10_000), seed=seed, noise=NoiseSpec(kind="ar1", std=0.02, phi=0.5))
    assert np.ptp(rec.q) == 0.0
    qd = rec.qd - np.mean(rec.qd)
    _within(record_property, "std_relative", abs(np.std(qd) / 0.02 - 1.0), tols[0])
    _within(record_property, "lag1", abs(np.corrcoef(qd[:-1], qd[1:])[0, 1] - 0.5), tols[1])


# per seed (mean period, start of motion [s]) measured 8.3e-3, 1.4e-6; 3.0e-3, 1.9e-6; 3.6e-3, 2.1e-6; the period std
# 0.0195-0.0214 and the angle against the integrated velocity 6.8e-3 rad on all three
@pytest.mark.parametrize("seed, tols", [(0, (0.03, 5e-6)), (1, (0.012, 7e-6)), (2, (0.014, 8e-6))])
def test_jitter_gives_the_period_std_and_the_physics_follows_it(seed, tols, record_property):
    rec = independent_recording(TRUTH, _step(), noise=QUIET, jitter=0.15, seed=seed)
    periods = np.diff(rec.t)
    _within(record_property, "period_std_relative", abs(np.std(periods) / DT / 0.15 - 1.0), 0.08)
    _within(record_property, "period_mean_relative", abs(np.mean(periods) / DT - 1.0), tols[0])
    _within(record_property, "start", abs(_breakaway_time(rec) - rec.t[100]), tols[1])  # the command acts at t[100]
    chirp = independent_recording(TRUTH, ramp_chirp(duration=20.0), noise=QUIET, jitter=0.15, seed=seed)
    area = np.concatenate([[0.0], np.cumsum(0.5 * (chirp.qd[1:] + chirp.qd[:-1]) * np.diff(chirp.t))])
    _within(
        record_property, "angle_vs_area", np.max(np.abs(chirp.q - chirp.q[0] - area)), 0.025
    )  # 0.25 rad if t were not the simulated instants


def test_quantisation_grid_visible_with_a_small_velocity_range():
    rec = independent_recording(TRUTH, ramp_chirp(duration=20.0, amplitude=0.12), qd_range=15.0, noise=QUIET)
    step = 30.0 / 65535
    u = (rec.qd + 15.0) / step
    np.testing.assert_allclose(u, np.round(u), atol=1e-6)
    assert np.min(np.diff(np.unique(rec.qd))) == pytest.approx(step, rel=1e-6)
    uq = (rec.q + 4 * math.pi) / (8 * math.pi / 65535)
    np.testing.assert_allclose(uq, np.round(uq), atol=1e-6)
    assert np.max(np.abs(rec.qd)) <= 15.0
    assert rec.meta["qd_range"] == 15.0


def test_deterministic_for_a_seed():
    kw = {"jitter": 0.1, "noise": NoiseSpec(kind="lowpass", std=0.02, cutoff_hz=40.0)}
    a, b = (independent_recording(TRUTH, RAMP, seed=5, **kw) for _ in range(2))
    c = independent_recording(TRUTH, RAMP, seed=6, **kw)
    for name in ("t", "tau_cmd", "q", "qd", "tau_meas", "temp_c"):
        np.testing.assert_array_equal(getattr(a, name), getattr(b, name))
    assert not np.array_equal(a.qd, c.qd) and not np.array_equal(a.t, c.t)
    np.testing.assert_array_equal(ramp_chirp(rng=np.random.default_rng(1)), ramp_chirp(rng=np.random.default_rng(1)))


def test_velocity_observer_lags_like_a_first_order_filter(record_property):
    tau, cutoff = 0.3, 20.0
    rec = independent_recording(TRUTH, _step(tau, 100, 1000), noise=QUIET, velocity_filter_hz=cutoff)
    T, tf, vinf = TRUTH["J"] / TRUTH["Dv"], 1.0 / (2 * math.pi * cutoff), (tau - TRUTH["Dc"]) / TRUTH["Dv"]
    t = rec.t[100:] - rec.t[100]
    expected = vinf * (1.0 - (T * np.exp(-t / T) - tf * np.exp(-t / tf)) / (T - tf))
    _within(
        record_property, "observer_relative", np.max(np.abs(rec.qd[100:] - expected)) / vinf, 1.2e-3
    )  # measured 3.3e-4


def test_ramp_chirp_shapes_and_variation():
    nominal = ramp_chirp(duration=30.0)
    assert nominal.size == 15000
    assert np.max(np.abs(nominal)) == pytest.approx(0.2, rel=1e-12)  # the ramps' peak, exactly
    np.testing.assert_array_equal(nominal, ramp_chirp(duration=30.0))
    varied = [ramp_chirp(duration=30.0, rng=np.random.default_rng(s)) for s in range(3)]
    assert all(v.size == 15000 for v in varied) and not np.array_equal(varied[0], varied[1])


@pytest.mark.parametrize("seed", [None, 0, 1])
def test_opposing_chirp_drives_against_the_motion(seed):
    rng = None if seed is None else np.random.default_rng(seed)
    rec = independent_recording(TRUTH, ramp_chirp(opposing=True, duration=30.0, rng=rng), noise=QUIET)
    against = (rec.tau_cmd * rec.qd < 0.0) & (np.abs(rec.qd) > 2.0) & (np.abs(rec.tau_cmd) > 0.01)
    assert against.sum() >= 200
    assert np.max(np.abs(rec.qd)) < 50.0


def test_every_effect_at_once_passes_the_sanity_layer():
    truth = {
        **TRUTH,
        **{"Ds": 0.13, "ws": 0.05, "amplitude": 0.01, "harmonic": 6.0, "phase": 0.3, "delay": 0.012},
        **{"width": 0.01, "Dc_rate": 5e-4, "Kl": 0.05, "bump_dF": 0.02, "bump_q0": 1.0, "bump_q1": 1.5},
        **{"vib_amp": 0.005, "vib_hz": 37.0},
    }
    rec = independent_recording(truth, ramp_chirp(duration=20.0), jitter=0.05, velocity_filter_hz=80.0, seed=2)
    assert rec.validate() == []
    assert rec.meta["generator"] == "sysid.experiment.independent" and rec.meta["truth"] == truth
    assert rec.meta["noise"]["kind"] == "white" and rec.meta["seed"] == 2 and rec.meta["jitter"] == 0.05
    plain = independent_recording(TRUTH, ramp_chirp(duration=20.0), jitter=0.05, velocity_filter_hz=80.0, seed=2)
    assert np.max(np.abs(rec.q - plain.q)) > 0.1


MOTOR = {"J": 2e-3, "Dc": 0.03, "Dv": 0.002, "kt": 0.3, "R": 3.0}  # 0.1 N m/V, back-EMF damping 0.03 N m s/rad
LUGRE = {"J": 5.2e-4, "Dc": 0.09, "Dv": 0.006, "sigma0": 4.0, "Fs": 0.12, "vs": 0.8}


# measured 6.7e-6, 3.0e-5, 5.4e-5 relative (the u16 velocity step 1.5e-3 rad/s dominates)
@pytest.mark.parametrize("duty, tol", [(0.5, 2.5e-5), (-0.3, 1.2e-4), (0.2, 2e-4)])
def test_dc_motor_steady_speed_includes_the_back_emf(duty, tol, record_property):
    rec = independent_recording(MOTOR, np.full(2000, duty), noise=QUIET, supply_voltage=12.0)
    drive, damping = 12.0 * duty * 0.3 / 3.0, 0.002 + 0.3**2 / 3.0
    expected = math.copysign(abs(drive) - 0.03, drive) / damping
    _within(record_property, "speed_relative", abs(np.mean(rec.qd[-100:]) / expected - 1.0), tol)
    np.testing.assert_array_equal(rec.tau_cmd, 12.0 * rec.duty)
    assert rec.tau_meas is None and rec.meta["input"] == "duty" and rec.meta["supply_voltage"] == 12.0


def test_dc_motor_time_constant_is_j_over_total_damping(record_property):
    rec = independent_recording(MOTOR, _step(0.5, 100, 1000), noise=QUIET)
    T = MOTOR["J"] / (MOTOR["Dv"] + MOTOR["kt"] ** 2 / MOTOR["R"])  # 62.5 ms; 1 s without the back-EMF
    vinf = (0.6 - 0.03) / (MOTOR["Dv"] + 0.03)
    t = rec.t[100:] - rec.t[100]
    _within(
        record_property, "response_relative", np.max(np.abs(rec.qd[100:] - vinf * -np.expm1(-t / T))) / vinf, 1.2e-3
    )  # 3.4e-4
    below = independent_recording(MOTOR, np.full(500, 0.024), noise=QUIET)  # 0.0288 N m < Dc
    assert np.ptp(below.q) == 0.0 and below.duty[0] == 0.024


def test_dc_motor_dead_band_is_in_volts(record_property):
    rec = independent_recording({**MOTOR, "width": 1.0}, np.full(2000, 0.5), noise=QUIET)
    _within(
        record_property, "speed_relative", abs(np.mean(rec.qd[-100:]) / (((6.0 - 1.0) * 0.1 - 0.03) / 0.032) - 1), 2e-5
    )  # measured 4.9e-6


# measured 1.7e-6, 1.1e-4, 2.1e-5 rad: the u16 angle step (1.9e-4 rad) rounds each; tolerances 3.5-3.8x
@pytest.mark.parametrize("tau, tol", [(0.03, 6e-6), (0.06, 4e-4), (-0.09, 8e-5)])
def test_lugre_presliding_deflection_below_static_friction(tau, tol, record_property):
    rec = independent_recording(LUGRE, np.concatenate([np.linspace(0.0, tau, 2000), np.full(500, tau)]), noise=QUIET)
    # a slow ramp creeps (g = Fs): dz/dq = 1 - sigma0*|z|/Fs, and the rotor rests where sigma0*z = tau
    fs, s0 = LUGRE["Fs"], LUGRE["sigma0"]
    expected = math.copysign(fs / s0 * math.log1p(-abs(tau) / fs), tau)
    _within(record_property, "deflection", abs(rec.q[-1] - expected), tol)
    assert abs(rec.qd[-1]) < 1e-3


@pytest.mark.parametrize(
    "tau, tol", [(0.15, 1e-4), (0.3, 1.2e-4), (-0.2, 4.5e-5)]
)  # measured 2.8e-5, 3.0e-5, 1.1e-5 N m
def test_lugre_sliding_speed_balances_the_stribeck_curve(tau, tol, record_property):
    rec = independent_recording(LUGRE, np.full(3000, tau), noise=QUIET)
    v = float(np.mean(rec.qd[-100:]))
    g = LUGRE["Dc"] + (LUGRE["Fs"] - LUGRE["Dc"]) * math.exp(-((v / LUGRE["vs"]) ** 2))
    _within(record_property, "torque_balance", abs(math.copysign(g, v) + LUGRE["Dv"] * v - tau), tol)


def test_encoder_counts_quantise_the_angle_and_the_count_velocity(record_property):
    cpr = 4096
    rec = independent_recording(TRUTH, _step(0.3, 100, 1500), noise=QUIET, encoder_cpr=cpr, velocity_from_counts=True)
    counts = rec.q / (2 * math.pi / cpr)
    np.testing.assert_allclose(counts, np.round(counts), atol=1e-6)
    assert np.min(np.diff(np.unique(rec.q))) == pytest.approx(2 * math.pi / cpr, rel=1e-6)
    true = independent_recording(TRUTH, _step(0.3, 100, 1500), noise=QUIET)
    assert np.max(np.abs(rec.q - true.q)) < 2 * math.pi / cpr + 2e-4  # one count plus the u16 step
    resolution = 2 * math.pi / cpr * RATE  # 0.77 rad/s: one count per sample period
    assert np.ptp(rec.qd[-500:]) == pytest.approx(resolution, rel=1e-6)
    _within(
        record_property, "mean_velocity", abs(np.mean(rec.qd[-500:]) - np.mean(true.qd[-500:])), resolution / 250
    )  # measured 8.8e-4 rad/s, 3.5x


@pytest.mark.parametrize(
    "truth",
    [{"J": 1.0, "Dc": 0.1}, {**TRUTH, "Ds": 0.2}, {**TRUTH, "delay": 0.1}, {**TRUTH, "mu": 1.0}]
    + [{**LUGRE, "Dc_pos": 0.1, "Dc_neg": 0.1}, {**LUGRE, "Fs": 0.05}, {**TRUTH, "sigma1": 0.1}]
    + [{**TRUTH, "kt": 0.3}, {**MOTOR, "Kl": 0.1}, {**MOTOR, "R": 0.0}]
    + [{**TRUTH, "Dc_temp": 0.001}, {**MOTOR, **THERMAL}, {**LUGRE, **THERMAL}, {**TRUTH, **THERMAL, "temp_tau": 0.0}],
)
def test_bad_truth_is_refused(truth):
    with pytest.raises(ValueError):
        independent_recording(truth, RAMP)
