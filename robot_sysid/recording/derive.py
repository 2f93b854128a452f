"""Fields a log does not record, derived from those it does: body rates from the orientation, wheel rates from angles.

A column map (:mod:`robot_sysid.recording.columns`) may say ``"gyro_x": {"derive": "orientation"}`` (a
log without a gyro) or ``"qd_0": {"derive": "q_0"}`` (a log without wheel rates). The derivative is a
central difference (the rotation from sample k-1 to k+1 over t[k+1] - t[k-1]; one-sided at the ends),
then a centred moving average over :data:`SMOOTH_S` (the odd number of samples nearest 0.04 s: 5 at
100 Hz; the derivative of quantised angles is noisy). The smoothing lags nothing (centred) and keeps
96 % of a 3 Hz balancing motion at 100 Hz. SI units, radians.
"""

from __future__ import annotations

import numpy as np

from model_gen.rotations import step_rotation_vectors

SMOOTH_S = 0.04  # s, centred moving average after the central difference
HOW_GYRO = "derivative of the orientation (central difference, centred moving average over 0.04 s)"


def how_rate(angle_field: str) -> str:
    """How a wheel rate derived from ``angle_field`` (``q_k``) was made, as the recording's ``derived`` says."""
    return f"derivative of {angle_field} (central difference, centred moving average over {SMOOTH_S:g} s)"


def smooth_samples(t: np.ndarray, smooth_s: float = SMOOTH_S) -> int:
    """The odd number of samples nearest ``smooth_s`` [s] at the median step of ``t`` (at least 1)."""
    dt = float(np.median(np.diff(t))) if t.size > 1 else 1.0
    k = int(round(smooth_s / dt)) if dt > 0 else 1
    return max(1, k + 1 if k % 2 == 0 else k)


def centred_average(x: np.ndarray, width: int) -> np.ndarray:
    """Centred moving average of ``x`` (n, ...) along axis 0 over ``width`` (odd) samples, shrinking at the ends."""
    if width <= 1 or x.shape[0] < 2:
        return x.copy()
    half = width // 2
    c = np.concatenate([np.zeros((1, *x.shape[1:])), np.cumsum(x, axis=0)])
    n = x.shape[0]
    lo = np.clip(np.arange(n) - half, 0, n)
    hi = np.clip(np.arange(n) + half + 1, 0, n)
    count = (hi - lo).reshape(-1, *([1] * (x.ndim - 1)))
    return (c[hi] - c[lo]) / count


def body_rates(t: np.ndarray, quat: np.ndarray, smooth_s: float = SMOOTH_S) -> np.ndarray:
    """(n, 3) body-frame angular rates [rad/s] of the (n, 4) orientations ``quat`` (w, x, y, z) at times ``t`` [s]:
    what a gyro fixed to that frame reads, from the central difference of the orientation, smoothed."""
    t = np.asarray(t, dtype=float)
    step = step_rotation_vectors(np.asarray(quat, dtype=float))  # (n-1, 3): body rotation from k to k+1
    return centred_average(_central(step, np.diff(t)), smooth_samples(t, smooth_s))


def angle_rates(t: np.ndarray, q: np.ndarray, smooth_s: float = SMOOTH_S) -> np.ndarray:
    """(n,) rates [rad/s] of the unwrapped angle ``q`` [rad] at times ``t`` [s]: central difference, smoothed."""
    t = np.asarray(t, dtype=float)
    step = np.diff(np.asarray(q, dtype=float))
    return centred_average(_central(step, np.diff(t)), smooth_samples(t, smooth_s))


def _central(step: np.ndarray, dt: np.ndarray) -> np.ndarray:
    """Per-sample rates from the (n-1, ...) steps between samples over their (n-1,) durations: the two steps
    around each inner sample over their summed duration, one step at the ends."""
    dt = dt.reshape(-1, *([1] * (step.ndim - 1)))
    out = np.empty((step.shape[0] + 1, *step.shape[1:]))
    out[0], out[-1] = step[0] / dt[0], step[-1] / dt[-1]
    out[1:-1] = (step[:-1] + step[1:]) / (dt[:-1] + dt[1:])
    return out
