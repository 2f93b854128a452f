"""Fit metrics: NRMSE and fit % as in MATLAB's compare, residual whiteness as in resid."""

from __future__ import annotations

import math

import numpy as np
from scipy import stats


def nrmse(y: np.ndarray, y_hat: np.ndarray) -> float:
    """||y - y_hat|| / ||y - mean(y)|| (0 is perfect, 1 is no better than the mean)."""
    y, y_hat = np.asarray(y, float), np.asarray(y_hat, float)
    den = float(np.linalg.norm(y - y.mean()))
    return float(np.linalg.norm(y - y_hat)) / den if den > 0 else float("inf")


def fit_percent(nrmse_value: float) -> float:
    """MATLAB compare's fit: (1 - NRMSE) * 100 [%]."""
    return (1.0 - nrmse_value) * 100.0


def autocorrelation(e: np.ndarray, max_lag: int) -> np.ndarray:
    """Normalised autocorrelation r(k)/r(0) of ``e`` for lags 0..max_lag (via FFT)."""
    e = np.asarray(e, float) - np.mean(e)
    n = e.size
    f = np.fft.rfft(e, 2 * n)
    acf = np.fft.irfft(f * np.conj(f))[: max_lag + 1]
    return acf / acf[0] if acf[0] > 0 else np.zeros(max_lag + 1)


def cross_correlation(e: np.ndarray, u: np.ndarray, max_lag: int) -> np.ndarray:
    """Normalised cross-correlation of residual e(t) with input u(t - k), k = 0..max_lag."""
    e = np.asarray(e, float) - np.mean(e)
    u = np.asarray(u, float) - np.mean(u)
    n = e.size
    den = math.sqrt(float(e @ e) * float(u @ u))
    if den == 0:
        return np.zeros(max_lag + 1)
    return np.array([float(e[k:] @ u[: n - k]) for k in range(max_lag + 1)]) / den


def whiteness(e: np.ndarray, max_lag: int = 25, confidence: float = 0.99) -> dict:
    """Residual whiteness test: autocorrelation band (as MATLAB resid) and Ljung-Box.

    The residual is called white when the Ljung-Box p-value exceeds 1 - confidence.
    """
    e = np.asarray(e, float)
    n = e.size
    max_lag = int(min(max_lag, max(n // 4, 1)))
    acf = autocorrelation(e, max_lag)[1:]
    band = float(stats.norm.ppf(0.5 + confidence / 2.0) / math.sqrt(n))
    lags = np.arange(1, max_lag + 1)
    q = float(n * (n + 2) * np.sum(acf**2 / (n - lags)))
    p = float(stats.chi2.sf(q, max_lag))
    return {
        "lags": max_lag,
        "band": band,
        "max_abs_acf": float(np.max(np.abs(acf))),
        "fraction_outside_band": float(np.mean(np.abs(acf) > band)),
        "ljung_box_q": q,
        "ljung_box_p": p,
        "white": bool(p > 1.0 - confidence),
    }
