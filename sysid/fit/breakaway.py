"""Breakaway torque read directly off a ramp: the torque at which the wheel starts to move.

Independent of the model fit: for every transition from rest to motion the
onset time t0 is found by fitting v(t) = a*(t - t0)^2 + b*(t - t0) - c*(t - t0)^3
(a, b, c >= 0: drag only slows the growth) to the first
samples of motion (a torque ramp through breakaway makes the velocity grow
quadratically; a step makes it grow linearly; the cubic term absorbs viscous drag), and the breakaway torque is the
commanded torque at t0.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
from scipy.optimize import nnls

from sysid.fit.problem import noise_level
from sysid.recording.base import Recording
from tribology.errors import FitError

REST_S = 0.1  # no sustained motion for this long before an onset counts as a breakaway


def _runs(mask: np.ndarray) -> list[tuple[int, int]]:
    """[start, stop) index pairs of the True runs of ``mask``."""
    d = np.diff(np.concatenate([[0], mask.astype(np.int8), [0]]))
    return list(zip(np.flatnonzero(d == 1), np.flatnonzero(d == -1)))


def _onset(
    t: np.ndarray, v: np.ndarray, tau: np.ndarray, rest_end: int, first: int, sigma: float
) -> tuple[float, float]:
    """Fit the onset time between ``rest_end`` (at rest) and ``first`` (first moving sample); return (t0, tau(t0))."""
    s = np.sign(v[first])
    stop = first
    while stop < len(v) and s * v[stop] < max(20.0 * sigma, 0.3) and stop - first < 200:
        stop += 1
    idx = np.arange(rest_end, max(stop, first + 5))
    tt, vv = t[idx], s * v[idx]
    best = (np.inf, t[first])
    for t0 in np.linspace(t[rest_end], t[first], 200):
        x = np.clip(tt - t0, 0.0, None)
        A = np.column_stack([x * x, x, -x * x * x])
        coef, rnorm = nnls(A, vv)
        sse = rnorm * rnorm
        if sse < best[0]:
            best = (sse, t0)
    t0 = best[1]
    return float(t0), float(np.interp(t0, t, tau))


def detect_breakaway(recordings: Sequence[Recording]) -> dict:
    """Breakaway torque per direction from every rest -> motion transition under a rising torque.

    Returns ``{"pos": {...}, "neg": {...}, "noise_qd": sigma}``, each direction with
    ``tau`` (median over events, N m; None when the recording never moved that way),
    ``n_events`` and the list of ``events`` (t0 [s], tau [N m], source).
    Raises FitError when the motor never breaks away at all.
    """
    out: dict = {"pos": {"events": []}, "neg": {"events": []}}
    peak, sigmas = 0.0, []
    for rec in recordings:
        sigma = noise_level(rec.qd)
        sigmas.append(sigma)
        peak = max(peak, float(np.max(np.abs(rec.tau_cmd))))
        thr = max(5.0 * sigma, 0.05)
        moving = np.abs(rec.qd) > thr
        # a moving run must last 10 samples to count (noise spikes do not)
        runs = [(a, b) for a, b in _runs(moving) if b - a >= 10]
        rest_n = int(round(REST_S / rec.dt))
        prev_end = 0
        for a, b in runs:
            direction = "pos" if rec.qd[a] > 0 else "neg"
            sgn = 1.0 if direction == "pos" else -1.0
            was_at_rest = a >= rest_n and a - prev_end >= rest_n
            prev_rest_start = prev_end
            prev_end = b
            if not was_at_rest:
                continue
            if sgn * rec.tau_cmd[a] <= 0:
                continue  # motion not driven by the command (e.g. a knock)
            t0, tau0 = _onset(rec.t, rec.qd, rec.tau_cmd, max(a - 5 * rest_n, prev_rest_start), a, sigma)
            out[direction]["events"].append({"t0": t0, "tau": tau0, "source": rec.label})
    n_events = len(out["pos"]["events"]) + len(out["neg"]["events"])
    if n_events == 0:
        raise FitError(
            f"motor never broke away: |qd| stayed at noise level while |tau_cmd| reached {peak:.3g} N m; "
            f"raise the ramp peak above the expected breakaway (e.g. --peak {max(2 * peak, 0.2):.2g}) "
            "or lengthen the ramp"
        )
    for direction in ("pos", "neg"):
        ev = out[direction]["events"]
        taus = [abs(e["tau"]) for e in ev]
        out[direction]["n_events"] = len(ev)
        out[direction]["tau"] = float(np.median(taus)) if taus else None
        out[direction]["tau_spread"] = float(np.ptp(taus)) if len(taus) > 1 else None
        if not taus:
            out[direction]["reason"] = "no rest-to-motion transition in this direction"
    out["noise_qd"] = float(np.median(sigmas))
    return out
