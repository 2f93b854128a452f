"""Residuals of a fitted model and where they live: time, motion regime, wheel angle, frequency, lagged input."""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass

import numpy as np
from scipy import signal

from sysid.diagnosis.thresholds import TWO_PI
from sysid.fit.metrics import cross_correlation
from sysid.fit.problem import OutputErrorProblem, Segment, noise_level
from tribology import (
    RotorModel,
)


@dataclass
class Residuals:
    t: np.ndarray
    v: np.ndarray  # measured velocity at the predicted sample
    q: np.ndarray  # measured angle at mid-step
    tau: np.ndarray  # command at the step
    free_run: np.ndarray  # measured - simulated (free run)
    one_step: np.ndarray  # measured - one-step-ahead prediction
    torque: np.ndarray  # one-step residual as a torque, J/h * one_step [N m]
    moving: np.ndarray
    w: np.ndarray
    sim: np.ndarray


def residuals(model: RotorModel, values: Mapping[str, float], segments: Sequence[Segment]) -> Residuals:
    prob = OutputErrorProblem(model, segments, [], values)
    sim = prob.simulate(values)
    pred = prob.one_step(values)
    d = prob.data
    y = d["y"]
    w = d["w"] > 0
    t_next = np.concatenate([np.append(r.t[a + 1 : b], r.t[b - 1]) for r, a, b in segments])
    one = y - pred
    thr = max(5.0 * noise_level(y), 0.05)
    return Residuals(
        t=t_next,
        v=y,
        q=d["q"],
        tau=d["tau"],
        free_run=y - sim,
        one_step=one,
        torque=values["J"] / d["h"] * one,
        moving=(np.abs(d["vmeas"]) > thr) & (np.abs(y) > thr) & w,
        w=w,
        sim=sim,
    )


def _ranges(
    t: np.ndarray, mask: np.ndarray, min_gap: float = 0.2, min_len: float = 0.0, limit: int = 12
) -> list[list[float]]:
    """Merge the True samples of ``mask`` into [t0, t1] ranges."""
    idx = np.flatnonzero(mask)
    if idx.size == 0:
        return []
    out = [[float(t[idx[0]]), float(t[idx[0]])]]
    for i in idx[1:]:
        if t[i] - out[-1][1] > min_gap or t[i] < out[-1][1]:
            out.append([float(t[i]), float(t[i])])
        else:
            out[-1][1] = float(t[i])
    out = [r for r in out if r[1] - r[0] >= min_len]
    if len(out) > limit:  # keep the longest
        out = sorted(sorted(out, key=lambda r: r[1] - r[0], reverse=True)[:limit])
    return [[round(a, 4), round(b, 4)] for a, b in out]


def _fourier_power(e: np.ndarray, q: np.ndarray, n_max: int) -> np.ndarray:
    """Normalised power of e projected on exp(i n q): ~Exp(1) for white e, n = 1..n_max."""
    e = e - e.mean()
    var = float(np.var(e))
    if e.size < 50 or var <= 0:
        return np.zeros(n_max)
    n = np.arange(1, n_max + 1)[:, None]
    z = np.exp(-1j * n * q[None, :]) @ e
    return (np.abs(z) ** 2 / (e.size * var)).ravel()


def locate(res: Residuals, sigma: float, dt: float) -> list[dict]:
    """Where the baseline residual departs from noise: time, state, angle, frequency, lagged input.

    ``sigma``: the velocity noise [rad/s]; ``dt``: the sample period [s]. One entry per finding, each with
    its ``kind``, the time ranges it covers and a ``detail`` line.
    """
    w = res.w
    sig_tq = float(np.std(res.torque[w])) if np.any(w) else 1.0  # spread of the residual torque [N m]
    # rolling RMS of the free-run residual over 0.25 s windows, and the windows above 3x the noise
    win = max(int(round(0.25 / dt)), 5)
    rms = np.sqrt(np.convolve(np.where(w, res.free_run, 0.0) ** 2, np.ones(win) / win, mode="same"))
    big = (rms > 3.0 * sigma) & w
    moving = res.moving & (np.abs(res.v) > 3 * sigma)
    return [
        *_in_time(res, rms, big, sigma),
        *_in_regimes(res, moving, sigma, sig_tq, dt),
        *_by_direction(res, moving, sig_tq),
        *_time_trend(res, moving),
        *_in_wheel_angle(res, moving, sigma),
        *_in_spectrum(res, big, dt),
        *_input_lag(res, dt),
    ]


def _in_time(res: Residuals, rms: np.ndarray, big: np.ndarray, sigma: float) -> list[dict]:
    """Time windows whose free-run residual RMS (``rms``, [rad/s]) is above 3x the noise (``big``)."""
    if not np.any(big):
        return []
    return [
        {
            "kind": "time",
            "t_ranges": _ranges(res.t, big),
            "peak_rms": float(rms[big].max()),
            "noise": sigma,
            "detail": "free-run residual RMS over 0.25 s windows above 3x the noise",
        }
    ]


def _in_regimes(res: Residuals, moving: np.ndarray, sigma: float, sig_tq: float, dt: float) -> list[dict]:
    """Motion regimes (stuck, near zero velocity, reversals, high speed, acceleration) with a loud free-run
    residual or a biased one-step residual torque."""
    out = []
    w, v, fr, tq = res.w, res.v, res.free_run, res.torque
    vmax = float(np.max(np.abs(v[w]))) if np.any(w) else 0.0
    acc = np.gradient(signal.savgol_filter(v, 31, 3) if v.size > 31 else v, dt)
    sgn = np.sign(signal.savgol_filter(v, 31, 3) if v.size > 31 else v)
    flips = np.flatnonzero(np.diff(sgn) != 0)
    near_rev = np.zeros(v.size, bool)
    for i in flips:
        near_rev[max(0, i - int(0.1 / dt)) : i + int(0.1 / dt)] = True
    regimes = {
        "stuck": w & (np.abs(res.sim) == 0),
        "near_zero_velocity": moving & (np.abs(v) < max(1.0, 0.05 * vmax)),
        "reversal": w & near_rev,
        "high_speed": moving & (np.abs(v) > 0.7 * vmax),
        "acceleration": moving & (np.abs(acc) > 0.5 * np.max(np.abs(acc[moving]))) if np.any(moving) else moving,
    }
    for kind, m in regimes.items():
        if np.count_nonzero(m) < 50:
            continue
        ratio = float(np.sqrt(np.mean(fr[m] ** 2))) / sigma
        bias = float(np.mean(tq[m])) / (sig_tq / math.sqrt(np.count_nonzero(m)))
        if ratio > 2.0 or abs(bias) > 6.0:
            out.append(
                {
                    "kind": kind,
                    "t_ranges": _ranges(res.t, m & (np.abs(fr) > 2 * sigma)),
                    "rms_ratio": ratio,
                    "torque_bias_t": bias,
                    "detail": f"free-run residual {ratio:.1f}x noise in this regime",
                }
            )
    return out


def _by_direction(res: Residuals, moving: np.ndarray, sig_tq: float) -> list[dict]:
    """A friction-like one-step residual torque that differs between the two directions of motion."""
    v, tq = res.v, res.torque
    pos, neg = moving & (v > 0), moving & (v < 0)
    if np.count_nonzero(pos) <= 100 or np.count_nonzero(neg) <= 100:
        return []
    mp, mn = float(np.mean(tq[pos])), float(np.mean(-tq[neg]))
    se = sig_tq * math.sqrt(1 / np.count_nonzero(pos) + 1 / np.count_nonzero(neg))
    if not abs(mp - mn) > 6 * se:
        return []
    return [
        {
            "kind": "direction",
            "t_ranges": _ranges(res.t, pos if abs(mp) > abs(mn) else neg),
            "torque_offset": {"pos": mp, "neg": mn},
            "detail": "one-step residual torque differs between the two directions",
        }
    ]


def _time_trend(res: Residuals, moving: np.ndarray) -> list[dict]:
    """A friction-like residual torque that changes steadily with time (its slope [N m/s])."""
    if np.count_nonzero(moving) <= 200:
        return []
    f_like = res.torque[moving] * np.sign(res.v[moving])
    tt = res.t[moving]
    A = np.column_stack([np.ones(tt.size), tt - tt.mean()])
    coef, *_ = np.linalg.lstsq(A, f_like, rcond=None)
    se = float(np.std(f_like - A @ coef)) / (math.sqrt(tt.size) * float(np.std(tt)) + 1e-12)
    if not abs(coef[1]) > 6 * se:
        return []
    return [
        {
            "kind": "time_trend",
            "t_ranges": [[float(tt.min()), float(tt.max())]],
            "slope_torque_per_s": float(-coef[1]),
            "detail": "friction-like residual changes steadily with time",
        }
    ]


def _in_wheel_angle(res: Residuals, moving: np.ndarray, sigma: float) -> list[dict]:
    """A residual torque periodic in the wheel angle (its strongest harmonic), and arcs of the angle where the
    friction-like residual stands out."""
    if np.count_nonzero(moving) <= 200:
        return []
    out = []
    tq = res.torque
    power = _fourier_power(tq[moving], res.q[moving], 64)
    n_best = int(np.argmax(power)) + 1
    if power[n_best - 1] > 30.0:
        out.append(
            {
                "kind": "position_periodic",
                "harmonic": n_best,
                "q_range": [0.0, TWO_PI],
                "power": float(power[n_best - 1]),
                "t_ranges": _ranges(res.t, moving & (np.abs(res.free_run) > 2 * sigma)),
                "detail": f"residual torque periodic in the wheel angle, {n_best} cycles/rev",
            }
        )
    return out + _arcs(res, moving)


def _arcs(res: Residuals, moving: np.ndarray, bins: int = 36) -> list[dict]:
    """Arcs of the wheel angle (runs of ``bins`` equal bins per turn, circular) where the mean friction-like
    residual torque departs from the median bin's by more than 5 standard errors."""
    qw = np.mod(res.q[moving], TWO_PI)
    f_like = res.torque[moving] * np.sign(res.v[moving])
    k = np.minimum((qw / TWO_PI * bins).astype(int), bins - 1)
    counts = np.bincount(k, minlength=bins)
    if not np.all(counts >= 10):
        return []
    means = np.bincount(k, f_like, bins) / counts
    se = np.std(f_like) / np.sqrt(counts)
    hot = np.abs(means - np.median(means)) > 5 * se
    if not np.any(hot) or np.all(hot):
        return []
    # contiguous runs of hot bins (circular)
    edges = TWO_PI * np.arange(bins + 1) / bins
    runs, start = [], None
    for i in range(bins):
        if hot[i] and start is None:
            start = i
        if start is not None and (not hot[i] or i == bins - 1):
            stop = i if not hot[i] else i + 1
            runs.append([float(edges[start]), float(edges[stop])])
            start = None
    out = []
    for lo, hi in runs:
        in_arc = moving.copy()
        in_arc[moving] = (qw >= lo) & (qw < hi)
        out.append(
            {
                "kind": "position_arc",
                "q_range": [round(lo, 4), round(hi, 4)],
                "t_ranges": _ranges(res.t, in_arc),
                "detail": "friction-like residual localized to this arc of the wheel angle",
            }
        )
    return out


def _in_spectrum(res: Residuals, big: np.ndarray, dt: float) -> list[dict]:
    """The three strongest peaks (above 0.05 Hz, 20x the median power) of the free-run residual's spectrum."""
    w = res.w
    if np.count_nonzero(w) <= 512:
        return []
    f, pxx = signal.welch(np.where(w, res.free_run, 0.0), fs=1.0 / dt, nperseg=1024)
    floor = np.median(pxx[1:])
    peaks, _ = signal.find_peaks(pxx, height=20 * floor)
    peaks = [p for p in peaks if f[p] > 0.05]
    return [
        {
            "kind": "frequency",
            "freq_hz": float(f[p]),
            "power_ratio": float(pxx[p] / floor),
            "t_ranges": _ranges(res.t, big) if np.any(big) else [],
            "detail": "spectral peak of the free-run residual",
        }
        for p in sorted(peaks, key=lambda p: -pxx[p])[:3]
    ]


def _input_lag(res: Residuals, dt: float) -> list[dict]:
    """The one-step residual correlated with the command increments some samples earlier (as MATLAB resid)."""
    w = res.w
    du = np.diff(res.tau, prepend=res.tau[0])
    if not (np.any(du != 0) and np.count_nonzero(w) > 200):
        return []
    max_lag = int(min(0.05 / dt, 50))
    cc = cross_correlation(np.where(w, res.one_step, 0.0), du, max_lag)
    band = 2.58 / math.sqrt(np.count_nonzero(w))
    k = int(np.argmax(np.abs(cc)))
    if not (abs(cc[k]) > 2 * band and k > 0):
        return []
    return [
        {
            "kind": "input_lag",
            "lag_s": k * dt,
            "xcorr": float(cc[k]),
            "band": band,
            "t_ranges": _ranges(res.t, np.abs(du) > np.percentile(np.abs(du), 99)),
            "detail": f"one-step residual correlates with the command {k} samples earlier",
        }
    ]
