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


@pytest.mark.parametrize("seed", [1, 2, 3])
@pytest.mark.parametrize("name", list(NOISES))
def test_level_within_3_percent_and_colour_named(name, seed):
    e = NOISES[name](np.random.default_rng(seed))
    model = estimate_noise(e, window=500)
    assert model.sigma == pytest.approx(e.std(), rel=0.03)
    assert (model.kind == "white") == (name == "white")
    innovations = model.prewhiten(e)
    lag1 = float(np.corrcoef(innovations[:-1], innovations[1:])[0, 1])
    # (a Butterworth's zero at Nyquist has no finite AR inverse: 0.98 before, about 0.2 after)
    assert abs(lag1) < 0.25, f"{model.kind} leaves lag-1 correlation {lag1:.2f}"


@pytest.mark.parametrize("seed", [1, 2])
@pytest.mark.parametrize("error", ["vibration", "slow"])
def test_model_error_on_white_noise_is_not_called_noise(error, seed):
    """White noise 0.02 plus a 7 Hz vibration or a slow error: the level stays the white noise's."""
    rng = np.random.default_rng(seed)
    t = np.arange(N) / RATE
    structure = 0.3 * np.sin(2 * np.pi * 7.0 * t) if error == "vibration" else 0.1 * np.sin(2 * np.pi * 0.5 * t) ** 3
    model = estimate_noise(_scaled(rng.normal(size=N)) + structure, window=500)
    assert model.sigma == pytest.approx(STD, rel=0.05)
    assert model.kind == "white"


def test_localised_error_does_not_move_the_level():
    """A residual burst in a tenth of the windows (a reversal the model misses) leaves the median level."""
    rng = np.random.default_rng(7)
    e = _ar1(rng, 0.5)
    e[:2000] += 0.2 * np.sin(np.linspace(0, 30, 2000))
    assert estimate_noise(e, window=500).sigma == pytest.approx(STD, rel=0.05)


def test_prewhitening_restarts_at_segment_starts():
    e = _ar1(np.random.default_rng(3), 0.8)
    model = estimate_noise(e, window=500)
    whole = model.prewhiten(e, starts=[0, 10000])
    assert np.allclose(whole[10000:], model.prewhiten(e[10000:]))
