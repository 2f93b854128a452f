"""Encoder-count recordings: counts -> output-shaft radians, and a velocity that tolerates jittered time stamps.

Brushed gear motors on a hobby driver often log only the encoder count, stamped by a
software loop at 100-200 Hz whose period jitters by 10-30 %. Such a recording has no
``qd`` column; its metadata gives ``counts_per_rev`` (counts per motor revolution, after
quadrature decoding) and ``gear_ratio`` (motor revolutions per output revolution), and its
position column is ``counts`` or ``q`` with ``q_units: counts``.

The velocity is the slope of a local quadratic least-squares fit to the angle over a fixed
time window around each sample (a Savitzky-Golay derivative evaluated on the actual time
stamps instead of a uniform grid). Why this estimator:

- it uses the time stamps as they are: a short or long interval only changes the weights of
  the fit. A finite difference divides a quantised angle step by a jittered interval and
  spikes (one count over a 2 ms interval instead of 5 ms is 2.5x the true speed);
- it is linear in the counts and non-causal (the recording is processed offline), so it has
  no lag, is exact for constant acceleration and has one parameter with a physical meaning,
  the window length W (``velocity_window`` [s] in the metadata; default the larger of 50 ms
  and 6 median periods);
- its errors are known: the bias is about q''' W^2/40 (a transient faster than W is rounded
  off), the noise about one count / (W sqrt(N)) for N samples in the window. A fixed-lag
  Kalman smoother with a constant-acceleration model does the same job, but needs a process
  noise to tune and is no better on this problem.

A time hole (``sanity.time_holes``) separates segments that are differentiated separately.
The timing jitter (std and max of |period - median| relative to the median) goes into
``meta["encoder"]`` and the recording's warnings.

What the fit compares: the simulated velocity against this derived velocity. It is a
smoothed signal, so its error is coloured noise (correlated over about W), not white: the
fit's Newey-West intervals account for that, the whiteness test will not call such a
residual white, and the model's transients are compared with their smoothed version
(J is biased when the mechanical time constant is not well above W).
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping
from typing import Any

import numpy as np

from sysid.recording.sanity import time_holes
from tribology.errors import RecordingError

DEFAULT_WINDOW_S = 0.05
DEFAULT_WINDOW_PERIODS = 6.0


def _positive(meta: Mapping[str, Any], key: str, where: str, units: str) -> float:
    if key not in meta:
        raise RecordingError(
            f"{where}: an encoder-count recording needs metadata {key} ({units}); "
            "give counts_per_rev (per motor revolution, after quadrature) and gear_ratio (motor revs per output rev)"
        )
    v = meta[key]
    if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v) or v <= 0:
        raise RecordingError(f"{where}: metadata {key} is {v!r}; expected a positive number ({units})")
    return float(v)


def rad_per_count(meta: Mapping[str, Any], where: str) -> float:
    """Output-shaft radians per encoder count from ``counts_per_rev`` and ``gear_ratio``."""
    cpr = _positive(meta, "counts_per_rev", where, "counts per motor revolution")
    gear = _positive(meta, "gear_ratio", where, "motor revolutions per output revolution")
    return 2.0 * math.pi / (cpr * gear)


def timing_jitter(t: np.ndarray) -> dict[str, float]:
    """Sample period statistics: median [s], std and max of |period - median| relative to the median."""
    dt = np.diff(np.asarray(t, float))
    if dt.size == 0:
        return {"period_median_s": math.nan, "jitter_std": math.nan, "jitter_max": math.nan}
    med = float(np.median(dt))
    return {
        "period_median_s": med,
        "jitter_std": float(np.std(dt) / med),
        "jitter_max": float(np.max(np.abs(dt - med)) / med),
    }


def _segment_velocity(t: np.ndarray, q: np.ndarray, window: float) -> np.ndarray:
    """Slope at every t[k] of the quadratic LS fit to (t, q) within |t - t[k]| <= window/2 (at least k-1..k+1);
    within window/2 of an end the window keeps its length and shifts inward (as Savitzky-Golay does)."""
    n = t.size
    if n < 3:
        return np.gradient(q, t) if n == 2 else np.zeros(n)
    half = 0.5 * window
    idx = np.arange(n)
    centre = np.clip(t, t[0] + half, t[-1] - half) if t[-1] - t[0] > window else np.full(n, 0.5 * (t[0] + t[-1]))
    lo = np.minimum(np.searchsorted(t, centre - half, side="left"), np.maximum(idx - 1, 0))  # near the ends the
    hi = np.maximum(np.searchsorted(t, centre + half, side="right"), np.minimum(idx + 2, n))  # window shifts inward
    lo = np.where(hi - lo < 3, np.maximum(hi - 3, 0), lo)  # at the ends: three samples at least
    hi = np.where(hi - lo < 3, np.minimum(lo + 3, n), hi)
    width = int(np.max(hi - lo))
    j = lo[:, None] + np.arange(width)[None, :]
    inside = j < hi[:, None]
    j = np.minimum(j, n - 1)
    scale = max(half, float(np.max(np.abs(t[j] - t[:, None]))))  # x in about [-1, 1]: a well-conditioned 3x3
    x = np.where(inside, (t[j] - t[:, None]) / scale, 0.0)
    y = np.where(inside, q[j] - q[:, None], 0.0)
    w = inside.astype(float)
    s = [np.sum(w * x**p, axis=1) for p in range(5)]
    A = np.stack(
        [np.stack([s[0], s[1], s[2]], -1), np.stack([s[1], s[2], s[3]], -1), np.stack([s[2], s[3], s[4]], -1)], -2
    )
    b = np.stack([np.sum(y, 1), np.sum(y * x, 1), np.sum(y * x * x, 1)], -1)  # y is 0 outside the window
    coef = np.linalg.solve(A, b[..., None])[..., 0]
    return coef[:, 1] / scale


def derive_velocity(t: np.ndarray, q: np.ndarray, window: float) -> np.ndarray:
    """Velocity [rad/s] from angles ``q`` [rad] at time stamps ``t`` [s] (module docstring), per hole-free segment."""
    t, q = np.asarray(t, float), np.asarray(q, float)
    qd = np.empty_like(q)
    bounds = [0, *time_holes(t).tolist(), t.size]
    for a, b in zip(bounds[:-1], bounds[1:]):
        qd[a:b] = _segment_velocity(t[a:b], q[a:b], window)
    return qd


def velocity_window(meta: Mapping[str, Any], period: float, where: str) -> float:
    """The differentiation window [s]: ``velocity_window`` from the metadata, else max(50 ms, 6 median periods)."""
    if "velocity_window" in meta:
        v = meta["velocity_window"]
        if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v) or not 0 < v <= 1.0:
            raise RecordingError(f"{where}: metadata velocity_window is {v!r}; expected seconds in (0, 1]")
        return float(v)
    return max(DEFAULT_WINDOW_S, DEFAULT_WINDOW_PERIODS * period)


def counts_to_state(
    t: np.ndarray,
    counts: np.ndarray,
    meta: dict[str, Any],
    where: str,
    sample: Callable[[int], str],
    qd: np.ndarray | None = None,
) -> tuple[np.ndarray, np.ndarray]:
    """(q [rad], qd [rad/s]) at the output shaft from encoder ``counts``; records the conversion in ``meta``.

    ``qd`` is derived (module docstring) unless the file has one. ``meta["encoder"]`` gets the
    scale, the method, the window and the timing jitter; ``meta["q_units"]`` becomes ``rad``
    (the recording now holds radians, so writing it back and reading it again converts nothing).
    """
    scale = rad_per_count(meta, where)
    t = np.asarray(t, float)
    counts = np.asarray(counts, float)
    bad = np.flatnonzero(~np.isfinite(counts))
    if bad.size:
        raise RecordingError(
            f"{where}: encoder counts have {bad.size} NaN/inf value(s), first at {sample(int(bad[0]))}"
        )
    frac = np.flatnonzero(np.abs(counts - np.round(counts)) > 1e-6)
    if frac.size:
        k = int(frac[0])
        raise RecordingError(
            f"{where}: encoder count {counts[k]:g} at {sample(k)} is not an integer (is the column in radians? "
            "then drop q_units: counts)"
        )
    q = counts * scale
    timing = timing_jitter(t) if t.size > 1 else {"period_median_s": math.nan, "jitter_std": 0.0, "jitter_max": 0.0}
    info: dict[str, Any] = {
        "counts_per_rev": float(meta["counts_per_rev"]),
        "gear_ratio": float(meta["gear_ratio"]),
        "rad_per_count": scale,
        **timing,
    }
    if qd is None:
        dts = np.diff(t)
        if t.size < 3 or not np.all(np.isfinite(dts)) or np.any(dts <= 0):
            qd = np.zeros_like(q)  # validate() names the bad time stamp
        else:
            window = velocity_window(meta, timing["period_median_s"], where)
            qd = derive_velocity(t, q, window)
            info.update(velocity="local quadratic least squares on the time stamps", window_s=window)
    else:
        info["velocity"] = "from the file"
    meta["encoder"] = info
    meta["q_units"] = "rad"
    return q, np.asarray(qd, float)
