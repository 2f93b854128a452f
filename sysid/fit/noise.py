"""Velocity noise model of a recording: marginal level and colour, estimated on a model's residual.

Real motors report a filtered velocity estimate, so the noise on ``qd`` is rarely
white, and differences of the velocity (which remove the motion) see only its
high-frequency part: they cannot tell a strongly smoothed noise's level. The level
and the colour are therefore read off the free-run residual of the nominal model,
where a correct model leaves exactly the noise. Missing physics lives in some
regimes (reversals, breakaway, an arc of the wheel angle), not everywhere, so the
statistics are medians over short windows: the variance and the autocorrelation
(lags 1..20) of each window, then their median across windows. A family of
autocorrelations of the filters velocity estimators use (white, exponential
smoothing = AR(1), an average of m samples, Butterworth low-pass of order 1 or 2,
each alone or over a white share) is matched to the median autocorrelation; the
best one gives an AR prewhitening filter (Yule-Walker) for likelihoods and
whiteness tests. A residual that is coloured everywhere by a physical cause (a
global vibration) is still caught by the spectrum and the candidates, not here.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from scipy.linalg import solve_toeplitz
from scipy.signal import butter, lfilter

FIT_LAGS = 20  # autocorrelation lags matched by the noise family
RHO_LAGS = 40  # lags of rho kept (and used for the prewhitening filter)
IMPULSE_SAMPLES = 600  # impulse-response length used for a filter's autocorrelation
WHITE_FLOOR = 0.001  # share of white noise assumed by the prewhitening filter
AR_ORDER = 8  # order of the Yule-Walker prewhitening filter
D3_AGREEMENT = 1.5  # a noise family must predict the third-difference variance within this factor
MISFIT_LIMIT = 1.3  # rms autocorrelation misfit allowed, times sqrt(windows) (clean noise: <= 0.8)
MIN_IMPROVEMENT = 3.0  # a richer family must beat the simpler one by this many sampling variances per lag


@dataclass(frozen=True)
class NoiseModel:
    """Stationary velocity noise: marginal std [rad/s], autocorrelation and its AR prewhitening filter."""

    kind: str  # white, ar1, ma, butter1, butter2, or white+<one of these>
    sigma: float
    params: dict
    rho: np.ndarray  # autocorrelation at lags 0..RHO_LAGS
    ar: np.ndarray  # e[k] = sum_j ar[j-1] e[k-j] + innovation
    misfit: float  # rms misfit of the matched autocorrelations (lags 1..FIT_LAGS)

    def prewhiten(self, r: np.ndarray, starts: Sequence[int] = (0,)) -> np.ndarray:
        """Innovations of ``r`` under this noise model, restarting the filter at each segment start."""
        r = np.asarray(r, float)
        if self.kind == "white":
            return r
        a = np.concatenate([[1.0], -self.ar])
        bounds = sorted(set(int(s) for s in starts) | {0}) + [r.size]
        out = np.empty_like(r)
        for lo, hi in zip(bounds[:-1], bounds[1:]):
            out[lo:hi] = lfilter(a, [1.0], r[lo:hi])
        return out

    def to_json(self) -> dict:
        return {
            "kind": self.kind,
            "sigma": self.sigma,
            "params": self.params,
            "rho_1_5": [round(float(x), 4) for x in self.rho[1:6]],
            "prewhitening_ar": [round(float(x), 4) for x in self.ar],
            "autocorrelation_misfit": self.misfit,
            "method": "median over 1 s windows of the nominal model's free-run residual: variance and autocorrelation "
            "(lags 1-20), matched to a family of velocity-filter noise models",
        }


def _rho_of_filter(b: Sequence[float], a: Sequence[float], white_fraction: float = 0.0) -> np.ndarray:
    """Autocorrelation (lags 0..RHO_LAGS) of white noise filtered by b/a, mixed with a white share."""
    impulse = np.zeros(IMPULSE_SAMPLES)
    impulse[0] = 1.0
    g = lfilter(b, a, impulse)
    cov = np.array([g[: g.size - k] @ g[k:] for k in range(RHO_LAGS + 1)])
    rho = cov / cov[0] * (1.0 - white_fraction)
    rho[0] = 1.0
    return rho


def _families() -> list[tuple[str, dict, np.ndarray]]:
    """Noise families as (kind, parameters, rho): the filters velocity estimators use, alone or over white noise."""
    coloured: list[tuple[str, dict, tuple]] = []
    for phi in np.round(np.arange(0.05, 0.976, 0.025), 3):  # exponential smoothing of the velocity
        coloured.append(("ar1", {"phi": float(phi)}, ([1.0], [1.0, -phi])))
    for m in range(2, 17):  # position differences over m samples / boxcar average
        coloured.append(("ma", {"m": m}, (np.ones(m) / m, [1.0])))
    for order in (1, 2):  # Butterworth low-pass (bilinear), cutoff as a fraction of Nyquist
        for wn in np.round(np.geomspace(0.03, 0.8, 30), 4):
            bb, aa = butter(order, wn)
            coloured.append((f"butter{order}", {"cutoff_nyquist": float(wn)}, (bb, aa)))
    out = [("white", {}, _rho_of_filter([1.0], [1.0]))]
    for kind, prm, (bb, aa) in coloured:
        out.append((kind, prm, _rho_of_filter(bb, aa)))
        for frac in (0.25, 0.5, 0.75):
            out.append((f"white+{kind}", {**prm, "white_fraction": frac}, _rho_of_filter(bb, aa, frac)))
    return out


_FAMILY_TABLE: list[tuple[str, dict, np.ndarray]] | None = None


def _table() -> list[tuple[str, dict, np.ndarray]]:
    global _FAMILY_TABLE
    if _FAMILY_TABLE is None:
        _FAMILY_TABLE = _families()
    return _FAMILY_TABLE


def _prewhitening(rho: np.ndarray, order: int = AR_ORDER) -> np.ndarray:
    """Yule-Walker AR filter of ``rho``, with a small white floor so spectra that vanish at Nyquist stay invertible."""
    if np.allclose(rho[1:], 0.0):
        return np.zeros(0)
    r = (1.0 - WHITE_FLOOR) * rho
    r[0] = 1.0
    return solve_toeplitz(r[:order], r[1 : order + 1])


def estimate_noise(residual: np.ndarray | Sequence[np.ndarray], window: int = 500) -> NoiseModel:
    """Noise model of free-run velocity residuals [rad/s] (one array per recording, pooled)."""
    arrays = [np.asarray(residual, float)] if isinstance(residual, np.ndarray) else [np.asarray(r) for r in residual]
    variances, autocorrs = [], []
    for r in arrays:
        r = r[np.isfinite(r)]
        for lo in range(0, r.size - window + 1, window):
            x = r[lo : lo + window]
            var = float(x @ x) / x.size
            if var <= 0:
                continue
            variances.append(var)
            autocorrs.append([float(x[:-j] @ x[j:]) / x.size / var for j in range(1, FIT_LAGS + 1)])
    if not variances:
        return NoiseModel("white", 1e-6, {}, _rho_of_filter([1.0], [1.0]), np.zeros(0), 0.0)
    measured = np.median(np.asarray(autocorrs), axis=0)
    level = float(np.median(variances))
    d3_var = _d3_variance(arrays)
    fits = [
        (float(np.sum((rho[1 : FIT_LAGS + 1] - measured) ** 2)), _complexity(kind), kind, params, rho)
        for kind, params, rho in _table()
        if _explains_high_frequency(rho, level, d3_var)
    ]
    n_windows = len(variances)
    fits = [f for f in fits if math.sqrt(f[0]) <= MISFIT_LIMIT / math.sqrt(n_windows)]
    if not fits:  # no velocity filter makes this residual: its slow part is structure, the noise is white
        sigma = max(math.sqrt(d3_var / 20.0), 1e-6)
        return NoiseModel(
            "white", sigma, {"level_from": "third differences"}, _rho_of_filter([1.0], [1.0]), np.zeros(0), 0.0
        )
    # the simplest family whose misfit is within the sampling error of the best one
    tolerance = MIN_IMPROVEMENT * FIT_LAGS / (window * n_windows)
    floor = min(f[0] for f in fits)
    sse, _, kind, params, rho = min((f for f in fits if f[0] <= floor + tolerance), key=lambda f: (f[1], f[0]))
    sigma = max(math.sqrt(level), 1e-6)
    ar = _prewhitening(rho) if kind != "white" else np.zeros(0)
    return NoiseModel(kind, sigma, params, rho, ar, math.sqrt(sse))


def _d3_variance(arrays: Sequence[np.ndarray]) -> float:
    """Robust variance of the third differences (median absolute deviation) [rad^2/s^2]."""
    d3 = np.concatenate([np.diff(a, n=3) for a in arrays if a.size > 3] or [np.zeros(1)])
    return (1.4826 * float(np.median(np.abs(d3 - np.median(d3))))) ** 2


def _explains_high_frequency(rho: np.ndarray, level: float, d3_var: float) -> bool:
    """Does noise of variance ``level`` and autocorrelation ``rho`` give the measured third-difference variance?

    var(d3) = level*(20 - 30 rho1 + 12 rho2 - 2 rho3) for stationary noise. A residual made of white
    noise plus a slow model error has the error's variance in ``level`` but not in var(d3): a family
    matched to it would call the error noise, so it is ruled out.
    """
    predicted = level * (20.0 - 30.0 * rho[1] + 12.0 * rho[2] - 2.0 * rho[3])
    return d3_var / D3_AGREEMENT <= predicted <= d3_var * D3_AGREEMENT


def _complexity(kind: str) -> int:
    return 0 if kind == "white" else (2 if kind.startswith("white+") else 1)
