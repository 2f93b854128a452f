"""Proposals for physics outside the candidate list, on recordings with concealed out-of-list effects."""

from __future__ import annotations

import dataclasses
import functools
import math
import time

import numpy as np
import pytest

from sysid.diagnosis.proposals import propose
from sysid.diagnosis.residuals import Residuals, residuals
from sysid.diagnosis.scoring import score_candidate, time_split
from sysid.experiment.profiles import ChirpExperiment, RampExperiment
from sysid.experiment.synthetic import synthetic_recording
from sysid.fit.problem import equation_error_guess
from tribology import CoulombViscous, SensorSpec, friction_step

NOM = {"J": 5.2e-4, "Dc": 0.09, "Dv": 0.006}
RAMP = RampExperiment(rate=0.08, peak=0.18, cycles=2)
CHIRP = ChirpExperiment(amplitude=0.22, f0=0.4, f1=5.0, duration=18.0)
BRAKING = ChirpExperiment(amplitude=0.3, f0=1.0, f1=4.0, duration=18.0)  # the command opposes the motion at times
KEYS = {"term", "physics", "coefficient", "units", "train_r2", "heldout_gain"}
KEYS |= {"heldout_energy_before", "heldout_energy_after"}


class QuadraticDrag(CoulombViscous):
    """Drag torque 0.002*qd*|qd| [N m] besides Coulomb + viscous friction."""

    name = "quadratic_drag"

    def step(self, p, v, q, tau, h, t=0.0, temp=25.0, xp=None):
        return super().step(p, v, q, tau - 0.002 * v * abs(v), h, t, temp, xp)


class TimeVibration(CoulombViscous):
    """External 7 Hz disturbance torque of 0.02 N m (in time, not in wheel angle)."""

    name = "vibration"

    def step(self, p, v, q, tau, h, t=0.0, temp=25.0, xp=None):
        return super().step(p, v, q, tau + 0.02 * math.sin(2 * math.pi * 7.0 * t), h, t, temp, xp)


class TorqueFriction(CoulombViscous):
    """Dry friction rising with the transmitted torque: Dc + 0.15*|tau| [N m]."""

    name = "torque_dependent_friction"

    def step(self, p, v, q, tau, h, t=0.0, temp=25.0, xp=None):
        friction = p["Dc"] + 0.15 * abs(tau)
        return friction_step(v, tau, h, p["J"], p["Dv"], friction, friction, xp)


# Relative errors of the proposed coefficients (and the frequency's error [Hz]) measured on each case, 2026-12-25,
# `python3 -m pytest -q -n 0 tests/sysid/diagnosis/test_proposals.py` (seeded synthetic recordings: one run each);
# each tolerance is about 4x its own case's error
DRAG_TOLERANCE = {  # measured 0.0137, 0.0232 (ramp), 0.0439, 0.0342 (chirp)
    ("ramp", 31): 0.055,
    ("ramp", 32): 0.09,
    ("chirp", 31): 0.18,
    ("chirp", 32): 0.14,
}
VIBRATION_TOLERANCE = {33: 0.044, 34: 0.063}  # measured 0.0110, 0.0158
FREQ_TOLERANCE_HZ = 0.006  # measured 0.0015 Hz (seeds 33, 34 and the 25000-sample case), 4x
LOAD_TOLERANCE = {35: 0.3, 36: 0.15}  # measured 0.0856 (3.5x), 0.0371 (4x)

MODELS = {"clean": CoulombViscous(), "drag": QuadraticDrag(), "vibration": TimeVibration(), "load": TorqueFriction()}
EXPERIMENTS = {"ramp": RAMP, "chirp": CHIRP, "braking": BRAKING}


@functools.cache
def baseline_residuals(model: str, experiment: str, seed: int) -> tuple[Residuals, np.ndarray]:
    """Baseline Coulomb + viscous fit on the first 70 % and its residuals over the whole recording."""
    rec = synthetic_recording(
        NOM, EXPERIMENTS[experiment], model=MODELS[model], sensor=SensorSpec(qd_noise=0.03), seed=seed
    )
    rec.meta = {"motor_model": "rs05"}  # conceal the truth
    split = time_split([rec], 0.3)
    start = equation_error_guess([rec.slice(0, split.train[0][2])], CoulombViscous())
    values = score_candidate([], [start], split).values
    res = residuals(CoulombViscous(), {k: values[k] for k in ("J", "Dc", "Dv")}, split.full)
    train = np.arange(res.t.size) < split.train[0][2]
    return res, train


def top(model: str, experiment: str, seed: int) -> dict:
    res, train = baseline_residuals(model, experiment, seed)
    out = propose(res, train, dt=0.002)
    assert out, f"no proposal for {model}"
    for p in out:
        assert KEYS <= set(p) and p["heldout_gain"] > 0
        assert p["heldout_energy_after"] < p["heldout_energy_before"]
    assert [p["heldout_gain"] for p in out] == sorted((p["heldout_gain"] for p in out), reverse=True)
    return out[0]


@pytest.mark.parametrize("experiment", ["ramp", "chirp"])
@pytest.mark.parametrize("seed", [31, 32])
def test_quadratic_drag(experiment, seed, record_property):
    p = top("drag", experiment, seed)
    assert p["term"] == "qd*|qd|"
    error = abs(p["coefficient"] / -0.002 - 1.0)  # a torque added to the drive: negative
    record_property("coefficient_relative_error", error)
    assert error < DRAG_TOLERANCE[experiment, seed], error
    assert p["heldout_gain"] > 0.3


@pytest.mark.parametrize("seed", [33, 34])
def test_time_vibration(seed, record_property):
    p = top("vibration", "ramp", seed)
    freq_error, error = abs(p["freq_hz"] - 7.0), abs(p["coefficient"] / 0.02 - 1.0)
    record_property("freq_hz_error", freq_error)
    record_property("coefficient_relative_error", error)
    assert "t+phase" in p["term"] and freq_error < FREQ_TOLERANCE_HZ, freq_error
    assert error < VIBRATION_TOLERANCE[seed], error
    assert p["heldout_gain"] > 0.5


@pytest.mark.parametrize("seed", [35, 36])
def test_load_dependent_friction(seed, record_property):
    """Only a command opposing the motion separates |tau|*sign(qd) from tau (elsewhere they are equal)."""
    p = top("load", "braking", seed)
    assert p["term"] == "|tau|*sign(qd)"
    error = abs(p["coefficient"] / -0.15 - 1.0)
    record_property("coefficient_relative_error", error)
    assert error < LOAD_TOLERANCE[seed], error
    assert p["heldout_gain"] > 0.1


@pytest.mark.parametrize("experiment", ["ramp", "chirp", "braking"])
@pytest.mark.parametrize("seed", [37, 38])
def test_clean_recording_has_no_real_proposal(experiment, seed, record_property):
    res, train = baseline_residuals("clean", experiment, seed)
    gains = [p["heldout_gain"] for p in propose(res, train)]
    record_property("max_heldout_gain", max(gains, default=0.0))
    assert all(g < 0.01 for g in gains)


def test_coefficients_come_from_training_samples_only():
    res, train = baseline_residuals("vibration", "ramp", 33)
    base = top("vibration", "ramp", 33)
    noisy = np.where(train, res.torque, res.torque + np.random.default_rng(0).normal(0.0, 0.002, res.t.size))
    p = propose(dataclasses.replace(res, torque=noisy), train, dt=0.002)[0]
    assert p["term"] == base["term"] and p["coefficient"] == pytest.approx(base["coefficient"], rel=1e-9)
    assert p["heldout_energy_after"] > base["heldout_energy_after"]


def test_proposals_on_25000_samples_of_several_recordings(record_property):
    """The proposals on three recordings back to back (25,000+ samples); the time is recorded, not asserted."""
    res, train = baseline_residuals("vibration", "chirp", 39)
    n = 3  # three recordings back to back (time restarts at each)
    big = Residuals(**{f.name: np.concatenate([getattr(res, f.name)] * n) for f in dataclasses.fields(Residuals)})
    assert big.t.size >= 25_000
    t0 = time.perf_counter()
    out = propose(big, np.concatenate([train] * n))
    elapsed = time.perf_counter() - t0
    assert out
    record_property("freq_hz_error", abs(out[0]["freq_hz"] - 7.0))
    record_property("elapsed_s", elapsed)
    assert abs(out[0]["freq_hz"] - 7.0) < FREQ_TOLERANCE_HZ
