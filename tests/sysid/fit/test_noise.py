"""The velocity noise model: level and colour of filtered noise, and model error not taken for noise."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.signal import butter, lfilter

from sysid.fit.noise import estimate_noise

N = 20000
RATE = 500.0
STD = 0.02


def _scaled(e: np.ndarray) -> np.ndarray:
    return e / e.std() * STD


def _ar1(rng, phi):
    return _scaled(lfilter([1.0], [1.0, -phi], rng.normal(size=N + 500))[500:])


def _moving_average(rng, m):
    return _scaled(np.convolve(rng.normal(size=N + m), np.ones(m) / m, "valid")[:N])


def _butterworth(rng, cutoff_hz, order):
    b, a = butter(order, cutoff_hz / (RATE / 2))
    return _scaled(lfilter(b, a, rng.normal(size=N + 2000))[2000:])


NOISES = {
    "white": lambda rng: _scaled(rng.normal(size=N)),
    "ar1-0.2": lambda rng: _ar1(rng, 0.2),
    "ar1-0.5": lambda rng: _ar1(rng, 0.5),
    "ar1-0.8": lambda rng: _ar1(rng, 0.8),
    "ma-4": lambda rng: _moving_average(rng, 4),
    "ma-8": lambda rng: _moving_average(rng, 8),
    "butter1-40Hz": lambda rng: _butterworth(rng, 40.0, 1),
    "butter2-60Hz": lambda rng: _butterworth(rng, 60.0, 2),
}


# Per case: (relative error of the level, |lag-1 correlation of the innovations - LAG1_LEFT|), about 4x the values
# measured on that case (2026-12-25, `pytest -n 0 tests/sysid/fit/test_noise.py --junitxml=F -o junit_family=legacy`;
# seeded, deterministic)
CASE_TOL = {
    ("white", 1): (0.006, 0.05),  # measured 0.0014, 0.012
    ("white", 2): (0.006, 0.005),  # measured 0.0014, 0.0014
    ("white", 3): (0.008, 0.02),  # measured 0.002, 0.0053
    ("ar1-0.2", 1): (0.02, 0.06),  # measured 0.004, 0.016
    ("ar1-0.2", 2): (0.007, 0.004),  # measured 0.0017, 0.00093
    ("ar1-0.2", 3): (5e-06, 0.02),  # measured 1.3e-06, 0.0046
    ("ar1-0.5", 1): (0.001, 0.03),  # measured 0.00025, 0.0087
    ("ar1-0.5", 2): (0.01, 0.006),  # measured 0.0027, 0.0014
    ("ar1-0.5", 3): (0.01, 0.02),  # measured 0.0027, 0.005
    ("ar1-0.8", 1): (0.02, 0.03),  # measured 0.0051, 0.0072
    ("ar1-0.8", 2): (0.01, 0.01),  # measured 0.0032, 0.003
    ("ar1-0.8", 3): (0.02, 0.03),  # measured 0.0051, 0.0067
    ("ma-4", 1): (0.004, 0.06),  # measured 0.00097, 0.016
    ("ma-4", 2): (0.009, 0.1),  # measured 0.0022, 0.03
    ("ma-4", 3): (0.003, 0.1),  # measured 0.00078, 0.031
    ("ma-8", 1): (0.03, 0.15),  # measured 0.0084, 0.037
    ("ma-8", 2): (0.007, 0.2),  # measured 0.0017, 0.054
    ("ma-8", 3): (0.03, 0.2),  # measured 0.0079, 0.045
    ("butter1-40Hz", 1): (0.016, 0.1),  # measured 0.0039, 0.031
    ("butter1-40Hz", 2): (0.02, 0.07),  # measured 0.0056, 0.018
    ("butter1-40Hz", 3): (0.003, 0.2),  # measured 0.00072, 0.044
    ("butter2-60Hz", 1): (0.03, 0.04),  # measured 0.0066, 0.011
    ("butter2-60Hz", 2): (0.02, 0.03),  # measured 0.0045, 0.0083
    ("butter2-60Hz", 3): (0.014, 0.02),  # measured 0.0036, 0.0047
}
# a Butterworth's zero at Nyquist has no finite AR inverse: its lag-1 correlation 0.98 falls to about 0.21 (measured
# 0.199, 0.218, 0.215), every other process is whitened to about 0
LAG1_LEFT = {"butter2-60Hz": 0.21}


@pytest.mark.parametrize("seed", [1, 2, 3])
@pytest.mark.parametrize("name", list(NOISES))
def test_level_and_colour_named(name, seed, record_property):
    e = NOISES[name](np.random.default_rng(seed))
    model = estimate_noise(e, window=500)
    sigma_tol, lag1_tol = CASE_TOL[name, seed]
    error = abs(model.sigma / e.std() - 1.0)
    record_property("sigma_relative_error", error)
    assert error <= sigma_tol, (error, sigma_tol)
    assert (model.kind == "white") == (name == "white")
    innovations = model.prewhiten(e)
    lag1 = float(np.corrcoef(innovations[:-1], innovations[1:])[0, 1])
    record_property("innovation_lag1", lag1)
    assert abs(lag1 - LAG1_LEFT.get(name, 0.0)) <= lag1_tol, f"{model.kind} leaves lag-1 correlation {lag1:.3f}"


# relative error of the level measured 5.0e-4, 6.3e-4 (vibration, seeds 1, 2), 7.3e-4, 6.0e-4 (slow); about 4x
@pytest.mark.parametrize("seed", [1, 2])
@pytest.mark.parametrize("error, tols", [("vibration", {1: 2e-3, 2: 2.5e-3}), ("slow", {1: 3e-3, 2: 2.5e-3})])
def test_model_error_on_white_noise_is_not_called_noise(error, tols, seed, record_property):
    """White noise 0.02 plus a 7 Hz vibration or a slow error: the level stays the white noise's."""
    rng = np.random.default_rng(seed)
    t = np.arange(N) / RATE
    structure = 0.3 * np.sin(2 * np.pi * 7.0 * t) if error == "vibration" else 0.1 * np.sin(2 * np.pi * 0.5 * t) ** 3
    model = estimate_noise(_scaled(rng.normal(size=N)) + structure, window=500)
    record_property("sigma_relative_error", abs(model.sigma / STD - 1.0))
    assert model.sigma == pytest.approx(STD, rel=tols[seed])
    assert model.kind == "white"


def test_localised_error_does_not_move_the_level(record_property):
    """A residual burst in a tenth of the windows (a reversal the model misses) leaves the median level."""
    rng = np.random.default_rng(7)
    e = _ar1(rng, 0.5)
    e[:2000] += 0.2 * np.sin(np.linspace(0, 30, 2000))
    sigma = estimate_noise(e, window=500).sigma
    record_property("sigma_relative_error", abs(sigma / STD - 1.0))
    assert sigma == pytest.approx(STD, rel=0.025)  # measured 6.9e-3 relative; 3.6x


def test_prewhitening_restarts_at_segment_starts():
    e = _ar1(np.random.default_rng(3), 0.8)
    model = estimate_noise(e, window=500)
    whole = model.prewhiten(e, starts=[0, 10000])
    assert np.allclose(whole[10000:], model.prewhiten(e[10000:]))
