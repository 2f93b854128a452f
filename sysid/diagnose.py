"""Sim-vs-real diagnosis: locate the mismatch, name the missing physics, fit it, prove it on held-out data.

Pipeline (``diagnose``):

1. Baseline: Coulomb + viscous + inertia fitted on the first part of each
   recording (time split); free-run and one-step-ahead residuals everywhere.
2. Locate the mismatch in time, state (stuck, near-zero velocity, reversals,
   high speed, acceleration, direction), wheel angle (periodic or an arc),
   frequency (residual spectrum) and against the lagged input (cross-correlation).
3. Decide what the recording can test: coverage facts and, per candidate, the
   change a typical-size effect would make to the prediction against the noise.
4. Fit every testable candidate jointly with the nominal parameters (CasADi),
   score it on the held-out part; accept it only if it wins on both the training
   BIC and a held-out likelihood test, then add further effects greedily.
5. Verdict: ``explained`` when accepted effects bring the held-out residual to the
   noise level, ``unexplained`` when a structured residual remains (reported with
   where it lives, candidates that only helped are listed as partial), and
   ``no_missing_physics`` when the baseline already fits to the noise.
"""

from __future__ import annotations

import math
import os
import time
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field

import numpy as np
from scipy import signal

from tribology import (
    EFFECT_NAMES,
    CoulombViscous,
    ComposedModel,
    Effect,
    RotorModel,
    effect_by_name,
)

from .errors import FitError
from .fit import OutputErrorProblem, Segment, equation_error_guess, noise_level
from .metrics import cross_correlation, nrmse, whiteness
from .recording import Recording

TWO_PI = 2.0 * math.pi
BIC_MARGIN = 10.0  # required BIC improvement on the training part
EXPLAINED_EXCESS = 0.25  # remaining excess variance (fraction of noise variance) still called "explained"
STRUCTURED_EXCESS = 0.15  # baseline excess variance above which a residual counts as structured
DETECTABLE_SNR = 25.0  # sum(dv^2)/sigma^2 a typical-size effect must reach to be testable
MAX_EFFECTS = 3
CANDIDATE_TOL = 1e-7  # Ipopt tolerance of the candidate fits (scores compare residual energies)
MIN_RELATIVE_GAIN = 0.02  # an accepted effect must cut the held-out residual energy by at least 2 %


# ----------------------------------------------------------------------------------------
# data split and simulation helpers


@dataclass
class Split:
    train: list[Segment]
    test: list[Segment]
    full: list[Segment]


def time_split(recordings: Sequence[Recording], holdout: float) -> Split:
    train, test = [], []
    for r in recordings:
        s = int(round(r.n * (1.0 - holdout)))
        if s < 100 or r.n - s < 100:
            raise FitError(f"{r.label}: too short to hold out {holdout:.0%} ({r.n} samples); record longer")
        train.append((r, 0, s))
        test.append((r, s, r.n))
    return Split(train, test, [(r, 0, r.n) for r in recordings])


@dataclass
class Candidate:
    """One fitted model (nominal or with effects) and its scores."""

    effects: tuple[Effect, ...]
    values: dict[str, float]
    rss_train: float
    n_train: int
    k: int
    rss_test: float
    n_test: int
    nrmse_test: float
    fit_time_s: float
    iterations: int = 0

    @property
    def name(self) -> str:
        return "+".join(e.name for e in self.effects) or "coulomb_viscous"

    @property
    def bic(self) -> float:
        return self.n_train * math.log(self.rss_train / self.n_train) + self.k * math.log(self.n_train)


def _model(effects: Sequence[Effect]) -> RotorModel:
    return ComposedModel(effects) if effects else CoulombViscous()


def _free_names(model: RotorModel, effects: Sequence[Effect]) -> list[str]:
    fixed = {n for e in effects for n in e.integer}
    return [n for n in model.parameter_names() if n not in fixed]


def _rss(problem: OutputErrorProblem, values: Mapping[str, float]) -> float:
    v = problem.simulate(values)
    w = problem.data["w"] > 0
    return float(np.sum((v - problem.data["y"])[w] ** 2))


def _n(problem: OutputErrorProblem) -> int:
    return int(np.count_nonzero(problem.data["w"] > 0))


def _score(effects: Sequence[Effect], starts: Sequence[Mapping[str, float]], split: Split, n_fit: int = 2,
           max_iter: int = 100, tol: float = 1e-9) -> Candidate:
    """Screen the starts by simulation, fit the ``n_fit`` best on the training part, score the winner on the held-out part."""
    t0 = time.perf_counter()
    model = _model(effects)
    names = model.parameter_names()
    starts = [_clip(model, {k: float(s[k]) for k in names}) for s in starts]
    free = _free_names(model, effects)
    integer = [n for e in effects for n in e.integer]
    problems: dict[tuple, OutputErrorProblem] = {}

    def problem(s):
        key = tuple(s[n] for n in integer)  # one problem per integer setting (e.g. cogging harmonic)
        if key not in problems:
            problems[key] = OutputErrorProblem(model, split.train, free, dict(zip(integer, key)))
        return problems[key]

    ranked = sorted(starts, key=lambda s: _rss(problem(s), s)) if len(starts) > 1 else starts
    best: tuple[float, dict, OutputErrorProblem] | None = None
    iters = 0
    for s in ranked[:n_fit]:
        prob = problem(s)
        values, info = prob.solve(s, max_iter=max_iter, tol=tol)
        iters += info["iterations"]
        rss = _rss(prob, values)
        if best is None or rss < best[0]:
            best = (rss, values, prob)
    rss_train, values, prob = best
    test = OutputErrorProblem(model, split.test, free, {n: values[n] for n in integer})
    v = test.simulate(values)
    w = test.data["w"] > 0
    rss_test = float(np.sum((v - test.data["y"])[w] ** 2))
    return Candidate(tuple(effects), values, rss_train, _n(prob), len(free), rss_test, int(np.count_nonzero(w)),
                     nrmse(test.data["y"][w], v[w]), time.perf_counter() - t0, iters)


def _job(args) -> Candidate:
    effect, starts, n_fit, max_iter, _snr, split = args
    return _score([effect], starts, split, n_fit=n_fit, max_iter=max_iter, tol=CANDIDATE_TOL)


def _run_jobs(jobs: list, split: Split, workers: int) -> list[Candidate]:
    """Fit the candidates, on ``workers`` processes (fork) when there is more than one."""
    args = [(*job, split) for job in jobs]
    if workers <= 1 or len(jobs) < 2:
        return [_job(a) for a in args]
    import multiprocessing as mp
    from concurrent.futures import ProcessPoolExecutor

    # the heaviest first, so the two workers finish together
    order = sorted(range(len(args)), key=lambda i: -len(args[i][0].parameters) * args[i][2])
    with ProcessPoolExecutor(max_workers=workers, mp_context=mp.get_context("fork")) as pool:
        done = dict(zip(order, pool.map(_job, [args[i] for i in order])))
    return [done[i] for i in range(len(args))]


def _clip(model: RotorModel, values: Mapping[str, float]) -> dict[str, float]:
    return {n: float(np.clip(values[n], model.parameter(n).lower, model.parameter(n).upper)) for n in model.parameter_names()}


# ----------------------------------------------------------------------------------------
# residuals and where they live


@dataclass
class Residuals:
    t: np.ndarray
    v: np.ndarray  # measured velocity at the predicted sample
    q: np.ndarray  # measured angle at the step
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
    t_next = np.concatenate([np.append(r.t[a + 1:b], r.t[b - 1]) for r, a, b in segments])
    one = y - pred
    thr = max(5.0 * noise_level(y), 0.05)
    return Residuals(
        t=t_next, v=y, q=d["q"], tau=d["lags"][0], free_run=y - sim, one_step=one,
        torque=values["J"] / d["h"] * one, moving=(np.abs(d["vmeas"]) > thr) & (np.abs(y) > thr) & w, w=w,
        sim=sim,
    )


def _ranges(t: np.ndarray, mask: np.ndarray, min_gap: float = 0.2, min_len: float = 0.0, limit: int = 12) -> list[list[float]]:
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
    """Where the baseline residual departs from noise: time, state, angle, frequency, lagged input."""
    out: list[dict] = []
    w = res.w
    fr, os_, tq = res.free_run, res.one_step, res.torque
    sig_tq = float(np.std(tq[w])) if np.any(w) else 1.0
    # --- time windows: rolling RMS of the free-run residual
    win = max(int(round(0.25 / dt)), 5)
    rms = np.sqrt(np.convolve(np.where(w, fr, 0.0) ** 2, np.ones(win) / win, mode="same"))
    big = (rms > 3.0 * sigma) & w
    if np.any(big):
        out.append({"kind": "time", "t_ranges": _ranges(res.t, big), "peak_rms": float(rms[big].max()),
                    "noise": sigma, "detail": "free-run residual RMS over 0.25 s windows above 3x the noise"})
    # --- state regimes on the one-step residual torque
    v = res.v
    vmax = float(np.max(np.abs(v[w]))) if np.any(w) else 0.0
    acc = np.gradient(signal.savgol_filter(v, 31, 3) if v.size > 31 else v, dt)
    sgn = np.sign(signal.savgol_filter(v, 31, 3) if v.size > 31 else v)
    moving = res.moving & (np.abs(v) > 3 * sigma)
    flips = np.flatnonzero(np.diff(sgn) != 0)
    near_rev = np.zeros(v.size, bool)
    for i in flips:
        near_rev[max(0, i - int(0.1 / dt)):i + int(0.1 / dt)] = True
    regimes = {
        "stuck": w & (np.abs(res.sim) == 0),
        "near_zero_velocity": moving & (np.abs(v) < max(1.0, 0.05 * vmax)),
        "reversal": w & near_rev,
        "high_speed": moving & (np.abs(v) > 0.7 * vmax),
        "acceleration": moving & (np.abs(acc) > 0.5 * np.max(np.abs(acc[moving]))) if np.any(moving) else moving,
    }
    base = float(np.sqrt(np.mean(os_[w] ** 2))) if np.any(w) else 1.0
    for kind, m in regimes.items():
        if np.count_nonzero(m) < 50:
            continue
        ratio = float(np.sqrt(np.mean(fr[m] ** 2))) / sigma
        bias = float(np.mean(tq[m])) / (sig_tq / math.sqrt(np.count_nonzero(m)))
        if ratio > 2.0 or abs(bias) > 6.0:
            out.append({"kind": kind, "t_ranges": _ranges(res.t, m & (np.abs(fr) > 2 * sigma)),
                        "rms_ratio": ratio, "torque_bias_t": bias,
                        "detail": f"free-run residual {ratio:.1f}x noise in this regime"})
    # --- direction: friction-like residual differing between directions
    pos, neg = moving & (v > 0), moving & (v < 0)
    if np.count_nonzero(pos) > 100 and np.count_nonzero(neg) > 100:
        mp, mn = float(np.mean(tq[pos])), float(np.mean(-tq[neg]))
        se = sig_tq * math.sqrt(1 / np.count_nonzero(pos) + 1 / np.count_nonzero(neg))
        if abs(mp - mn) > 6 * se:
            out.append({"kind": "direction", "t_ranges": _ranges(res.t, pos if abs(mp) > abs(mn) else neg),
                        "torque_offset": {"pos": mp, "neg": mn},
                        "detail": "one-step residual torque differs between the two directions"})
    # --- time trend of friction-like residual
    if np.count_nonzero(moving) > 200:
        f_like = tq[moving] * np.sign(v[moving])
        tt = res.t[moving]
        A = np.column_stack([np.ones(tt.size), tt - tt.mean()])
        coef, *_ = np.linalg.lstsq(A, f_like, rcond=None)
        se = float(np.std(f_like - A @ coef)) / (math.sqrt(tt.size) * float(np.std(tt)) + 1e-12)
        if abs(coef[1]) > 6 * se:
            out.append({"kind": "time_trend", "t_ranges": [[float(tt.min()), float(tt.max())]],
                        "slope_torque_per_s": float(-coef[1]),
                        "detail": "friction-like residual changes steadily with time"})
    # --- position: periodic in the wheel angle, and localized arcs
    if np.count_nonzero(moving) > 200:
        qw = np.mod(res.q[moving], TWO_PI)
        power = _fourier_power(tq[moving], res.q[moving], 64)
        n_best = int(np.argmax(power)) + 1
        if power[n_best - 1] > 30.0:
            out.append({"kind": "position_periodic", "harmonic": n_best, "q_range": [0.0, TWO_PI],
                        "power": float(power[n_best - 1]),
                        "t_ranges": _ranges(res.t, moving & (np.abs(fr) > 2 * sigma)),
                        "detail": f"residual torque periodic in the wheel angle, {n_best} cycles/rev"})
        f_like = tq[moving] * np.sign(v[moving])
        bins = 36
        k = np.minimum((qw / TWO_PI * bins).astype(int), bins - 1)
        counts = np.bincount(k, minlength=bins)
        if np.all(counts >= 10):
            means = np.bincount(k, f_like, bins) / counts
            se = np.std(f_like) / np.sqrt(counts)
            hot = np.abs(means - np.median(means)) > 5 * se
            if np.any(hot) and not np.all(hot):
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
                for lo, hi in runs:
                    in_arc = moving.copy()
                    in_arc[moving] = (qw >= lo) & (qw < hi)
                    out.append({"kind": "position_arc", "q_range": [round(lo, 4), round(hi, 4)],
                                "t_ranges": _ranges(res.t, in_arc),
                                "detail": "friction-like residual localized to this arc of the wheel angle"})
    # --- frequency: peaks of the free-run residual spectrum
    if np.count_nonzero(w) > 512:
        f, pxx = signal.welch(np.where(w, fr, 0.0), fs=1.0 / dt, nperseg=1024)
        floor = np.median(pxx[1:])
        peaks, _ = signal.find_peaks(pxx, height=20 * floor)
        peaks = [p for p in peaks if f[p] > 0.05]
        for p in sorted(peaks, key=lambda p: -pxx[p])[:3]:
            out.append({"kind": "frequency", "freq_hz": float(f[p]), "power_ratio": float(pxx[p] / floor),
                        "t_ranges": _ranges(res.t, big) if np.any(big) else [],
                        "detail": "spectral peak of the free-run residual"})
    # --- lagged input: residual vs command increments (as MATLAB resid)
    du = np.diff(res.tau, prepend=res.tau[0])
    if np.any(du != 0) and np.count_nonzero(w) > 200:
        max_lag = int(min(0.05 / dt, 50))
        cc = cross_correlation(np.where(w, os_, 0.0), du, max_lag)
        band = 2.58 / math.sqrt(np.count_nonzero(w))
        k = int(np.argmax(np.abs(cc)))
        if abs(cc[k]) > 2 * band and k > 0:
            out.append({"kind": "input_lag", "lag_s": k * dt, "xcorr": float(cc[k]), "band": band,
                        "t_ranges": _ranges(res.t, np.abs(du) > np.percentile(np.abs(du), 99)),
                        "detail": f"one-step residual correlates with the command {k} samples earlier"})
    return out


# ----------------------------------------------------------------------------------------
# what the recording can test


def coverage(recordings: Sequence[Recording], sigma: float) -> dict:
    """Facts that decide which effects a recording can test."""
    pos = neg = slow = 0
    travel = 0.0
    revs_bins = np.zeros(36, int)
    dtau = []
    temp_range = 0.0
    reversals = 0
    duration = 0.0
    opposing = 0
    for r in recordings:
        thr = max(5 * sigma, 0.05)
        mv = np.abs(r.qd) > thr
        pos += int(np.count_nonzero(mv & (r.qd > 0)))
        neg += int(np.count_nonzero(mv & (r.qd < 0)))
        slow += int(np.count_nonzero(mv & (np.abs(r.qd) < 1.0)))
        travel += float(np.sum(np.abs(np.diff(r.q))[mv[1:]]))
        k = np.minimum((np.mod(r.q[mv], TWO_PI) / TWO_PI * 36).astype(int), 35)
        revs_bins += np.bincount(k, minlength=36)
        dtau.append(np.abs(np.diff(r.tau_cmd)) / np.diff(r.t))
        if r.temp_c is not None:
            temp_range = max(temp_range, float(np.ptp(r.temp_c)))
        s = np.sign(r.qd[mv])
        reversals += int(np.count_nonzero(np.diff(s) != 0))
        opposing += int(np.count_nonzero(mv & (np.sign(r.tau_cmd) * np.sign(r.qd) < 0)))
        duration += r.duration
    dtau_all = np.concatenate(dtau) if dtau else np.zeros(1)
    return {
        "duration_s": duration,
        "moving_pos_samples": pos,
        "moving_neg_samples": neg,
        "slow_sliding_samples": slow,
        "travel_rad": travel,
        "angle_bins_covered": int(np.count_nonzero(revs_bins >= 10)),
        "command_rate_p99": float(np.percentile(dtau_all, 99)),
        "temperature_range_c": temp_range,
        "direction_changes": reversals,
        "peak_torque": float(max(np.max(np.abs(r.tau_cmd)) for r in recordings)),
        "opposing_command_samples": opposing,
    }


def _probe(effect: Effect, base: Mapping[str, float], cov: dict) -> dict[str, float]:
    """Parameters of a typical-size effect, used to decide testability."""
    Dc = base["Dc"]
    name = effect.name
    headroom = max(cov.get("peak_torque", 2 * Dc) - Dc, 0.0)  # the probe must still let the wheel break away
    if name == "stribeck":
        return {"Ds": Dc + min(0.3 * Dc, 0.5 * headroom), "ws": 0.5}
    if name == "coulomb_asymmetry":
        return {"Dc_pos": 1.1 * Dc, "Dc_neg": 0.9 * Dc}
    if name == "cogging":
        return {"amplitude": 0.1 * Dc, "harmonic": 12.0, "phase": 0.0}
    if name == "latency":
        return {"delay": 0.005}
    if name == "deadzone":
        return {"width": 0.015}
    if name == "friction_drift":
        span = max(cov["duration_s"], 1e-3) if effect.parameters[0].name == "Dc_rate" else max(cov["temperature_range_c"], 1e-3)
        return {effect.parameters[0].name: 0.1 * Dc / span}
    if name == "lugre":
        return {"sigma0": 20.0, "Fs": Dc + min(0.2 * Dc, 0.5 * headroom), "vs": 0.5}
    if name == "position_dependent_friction":
        return {p.name: (0.15 * Dc if i % 2 == 0 else -0.15 * Dc) for i, p in enumerate(effect.parameters)}
    return effect.null(base)


def _coverage_reason(effect: Effect, cov: dict) -> str:
    name = effect.name
    if name == "coulomb_asymmetry" and min(cov["moving_pos_samples"], cov["moving_neg_samples"]) < 200:
        return "the wheel moved in one direction only (no reversals): run the ramp both ways"
    if name == "stribeck" and cov["slow_sliding_samples"] < 100:
        return "the wheel never slid slowly (|qd| < 1 rad/s): use a slower ramp or holds just above breakaway"
    if name in ("cogging", "position_dependent_friction") and (cov["travel_rad"] < TWO_PI or cov["angle_bins_covered"] < 30):
        return (f"no position coverage ({cov['travel_rad']:.1f} rad travelled, {cov['angle_bins_covered']}/36 angle bins): "
                "turn the wheel through at least one revolution")
    if name == "latency" and cov["command_rate_p99"] < 2.0:
        return (f"the command changes too slowly (p99 |dtau/dt| {cov['command_rate_p99']:.2g} N m/s) for a delay to "
                "show: add steps or a chirp")
    if name == "deadzone" and cov["opposing_command_samples"] < 50:
        return "the command never opposes the motion (no braking or reversals under torque): add a chirp or torque reversals"
    if name == "friction_drift":
        if effect.parameters[0].name == "Dc_temp" and cov["temperature_range_c"] < 2.0:
            return f"temperature spans only {cov['temperature_range_c']:.1f} K"
        if cov["duration_s"] < 10.0:
            return f"too short ({cov['duration_s']:.1f} s) to see friction drift"
    return ""


def testability(effect: Effect, base: Mapping[str, float], split: Split, sigma: float, cov: dict,
                nominal_jac: np.ndarray, base_sim: np.ndarray) -> tuple[bool, str, float]:
    """(testable, reason, SNR): would a typical-size effect change the prediction beyond the noise?

    The change a typical-size effect makes to the free-run prediction is projected
    onto what a re-fit of J, Dc, Dv cannot absorb (the complement of the nominal
    sensitivities ``nominal_jac``); its energy over the noise variance is the SNR.
    """
    model = _model([effect])
    probe = {**base, **{k: v for k, v in _probe(effect, base, cov).items()}}
    if "Dc" in effect.replaces:
        probe.pop("Dc", None)
    values = {n: probe.get(n, model.parameter(n).nominal) for n in model.parameter_names()}
    values = _clip(model, values)
    prob = OutputErrorProblem(model, split.full, [], values)
    w = prob.data["w"] > 0
    dv = (prob.simulate(values) - base_sim)[w]
    Jn = nominal_jac[w]
    dv = dv - Jn @ np.linalg.lstsq(Jn, dv, rcond=None)[0]
    snr = float(np.sum(dv**2) / sigma**2)
    reason = _coverage_reason(effect, cov)
    if snr < DETECTABLE_SNR:
        why = reason or "the excitation barely changes the prediction for a typical-size effect"
        return False, f"{why} (typical {effect.name} changes the prediction by SNR {snr:.1f} < {DETECTABLE_SNR:g})", snr
    if reason and effect.name in ("coulomb_asymmetry", "cogging", "position_dependent_friction"):
        return False, reason, snr
    return True, "", snr


# ----------------------------------------------------------------------------------------
# initial guesses per effect


@dataclass
class _EE:
    """Equation-error regressors on the moving training samples (Savitzky-Golay derivatives)."""

    qdd: np.ndarray
    qd: np.ndarray
    tau: np.ndarray
    q: np.ndarray
    t: np.ndarray
    temp: np.ndarray
    fine_tau: list  # per recording: (t, tau) for delayed commands


def _ee_data(recs: Sequence[Recording], sigma: float) -> _EE:
    cols: dict[str, list] = {k: [] for k in ("qdd", "qd", "tau", "q", "t", "temp")}
    fine = []
    for r in recs:
        if r.n < 31:
            continue
        qd_s = signal.savgol_filter(r.qd, 15, 3)
        qdd = signal.savgol_filter(r.qd, 15, 3, deriv=1, delta=r.dt)
        m = (np.abs(qd_s) > max(4 * sigma, 0.05)) & (np.abs(r.qd) < 0.95 * r.limits["qd_range"])
        # the command acting around sample k: mean of the zero-order hold over [t_k - dt/2, t_k + dt/2]
        tau_c = 0.5 * (r.tau_cmd + np.concatenate([[r.tau_cmd[0]], r.tau_cmd[:-1]]))
        for key, val in (("qdd", qdd), ("qd", qd_s), ("tau", tau_c), ("q", r.q), ("t", r.t),
                         ("temp", r.temp_c if r.temp_c is not None else np.full(r.n, 25.0))):
            cols[key].append(val[m])
        fine.append((r, m))
    return _EE(**{k: np.concatenate(v) if v else np.zeros(0) for k, v in cols.items()}, fine_tau=fine)


def _delayed_tau(ee: _EE, d: float) -> np.ndarray:
    """Mean zero-order-hold command over [t_k - dt/2, t_k + dt/2] delayed by d seconds."""
    out = []
    for r, m in ee.fine_tau:
        dt = r.dt
        sub = 8
        tt = r.t[:, None] + (np.arange(sub)[None, :] + 0.5) / sub * dt - 0.5 * dt - d
        idx = np.clip(np.floor((tt - r.t[0]) / dt).astype(int), 0, r.n - 1)
        out.append(r.tau_cmd[idx].mean(axis=1)[m])
    return np.concatenate(out) if out else np.zeros(0)


def _lstsq(cols: list[np.ndarray], b: np.ndarray) -> tuple[np.ndarray, float]:
    A = np.column_stack(cols)
    coef, *_ = np.linalg.lstsq(A, b, rcond=None)
    return coef, float(np.sum((A @ coef - b) ** 2))


def _ee_starts(effect: Effect, ee: _EE, base: Mapping[str, float]) -> list[dict]:
    """Starting values from an equation-error regression that includes the effect's linearisable terms."""
    if ee.qd.size < 50:
        return []
    sg = np.sign(ee.qd)
    core = [ee.qdd, ee.qd, sg]

    def nominal(coef):
        return {"J": max(coef[0], 1e-6), "Dv": max(coef[1], 1e-7), "Dc": max(coef[2], 0.0)}

    name = effect.name
    out = []
    if name == "cogging":
        res_best = []
        for n in range(1, 65):
            coef, sse = _lstsq(core + [-np.sin(n * ee.q), -np.cos(n * ee.q)], ee.tau)
            res_best.append((sse, n, coef))
        for sse, n, coef in sorted(res_best, key=lambda x: x[0])[:3]:
            a, c = coef[3], coef[4]
            out.append({**base, **nominal(coef), "amplitude": float(math.hypot(a, c)), "harmonic": float(n),
                        "phase": float(math.atan2(c, a))})
    elif name == "latency":
        best = min(((_lstsq(core, _delayed_tau(ee, d)), d) for d in np.arange(0.0, effect.max_delay + 1e-9, 0.001)),
                   key=lambda x: x[0][1])
        (coef, _), d = best
        out.append({**base, **nominal(coef), "delay": float(d)})
    elif name == "coulomb_asymmetry":
        coef, _ = _lstsq([ee.qdd, ee.qd, (sg > 0).astype(float), -(sg < 0).astype(float)], ee.tau)
        out.append({**base, "J": max(coef[0], 1e-6), "Dv": max(coef[1], 1e-7), "Dc_pos": max(coef[2], 0.0),
                    "Dc_neg": max(coef[3], 0.0)})
    elif name == "deadzone":
        best = min(((_lstsq(core, np.sign(ee.tau) * np.maximum(np.abs(ee.tau) - w, 0.0)), w)
                    for w in np.arange(0.0, 0.06, 0.0025)), key=lambda x: x[0][1])
        (coef, _), w = best
        out.append({**base, **nominal(coef), "width": float(w)})
    elif name == "friction_drift":
        x = ee.t if effect.parameters[0].name == "Dc_rate" else ee.temp - 25.0
        coef, _ = _lstsq(core + [x * sg], ee.tau)
        out.append({**base, **nominal(coef), effect.parameters[0].name: float(coef[3])})
    elif name == "position_dependent_friction":
        k = effect.knots
        xk = np.mod(ee.q, TWO_PI) / TWO_PI * k
        hats = [np.maximum(0.0, 1.0 - np.abs(xk - i - k * np.floor((xk - i) / k + 0.5))) * sg for i in range(k)]
        coef, _ = _lstsq([ee.qdd, ee.qd] + hats, ee.tau)
        offs = coef[2:]
        out.append({**base, "J": max(coef[0], 1e-6), "Dv": max(coef[1], 1e-7), "Dc": float(max(offs.mean(), 0.0)),
                    **{f"dDc_{i}": float(o - offs.mean()) for i, o in enumerate(offs)}})
    elif name in ("stribeck", "lugre"):
        for ws in (0.2, 0.5, 1.0, 2.0, 5.0):
            coef, _ = _lstsq(core + [np.exp(-(ee.qd / ws) ** 2) * sg], ee.tau)
            nom = nominal(coef)
            Ds = nom["Dc"] + coef[3]
            if name == "stribeck":
                out.append({**base, **nom, "Ds": float(max(Ds, 0.0)), "ws": ws})
            else:
                out += [{**base, **nom, "Fs": float(max(Ds, 0.0)), "vs": ws, "sigma0": s0} for s0 in (5.0, 50.0, 500.0)]
    else:
        coef, _ = _lstsq(core, ee.tau)
        out.append({**base, **nominal(coef), **effect.null(base)})
    return out


def _starts(effect: Effect, base: Mapping[str, float], ee: _EE) -> list[dict]:
    """Starting points: the effect-aware equation-error estimate plus a grid around the baseline."""
    Dc = base["Dc"]
    b = dict(base)
    name = effect.name
    grid: list[dict]
    if name == "stribeck":
        grid = [{**b, "Ds": Dc * f_s, "ws": ws} for ws in (0.2, 0.5, 1.0, 2.0, 5.0) for f_s in (1.1, 1.3, 1.6)]
    elif name == "coulomb_asymmetry":
        grid = [{**b, "Dc_pos": Dc, "Dc_neg": Dc}]
    elif name == "deadzone":
        grid = [{**b, "width": wd, "Dc": max(Dc - f * wd, 0.0)} for wd in (0.005, 0.01, 0.02, 0.04) for f in (0.0, 0.5, 1.0)]
    elif name == "lugre":
        grid = [{**b, "sigma0": s0, "Fs": Dc * f, "vs": vs} for s0 in (5.0, 20.0, 100.0, 1000.0)
                for f in (1.0, 1.3) for vs in (0.3, 1.0)]
    elif name in ("cogging", "latency"):
        grid = []
    else:
        grid = [{**b, **effect.null(b)}]
    return _ee_starts(effect, ee, base) + grid


def _presliding_evidence(res: Residuals, sigma: float, dt: float, Dc: float) -> tuple[float, float]:
    """LuGre pre-sliding: while the model says stuck, a bristle of stiffness sigma0 moves at v = (dtau/dt)/sigma0.

    Returns the t-statistic of the regression of measured velocity on the command
    rate over the stuck samples with |tau| < 0.7*Dc (well below breakaway, so an
    early or late breakaway of another cause does not count), and the implied
    sigma0 [N m/rad].
    """
    stuck = res.w & (res.sim == 0) & (np.abs(res.tau) < 0.7 * Dc)
    if np.count_nonzero(stuck) < 200:
        return 0.0, 50.0
    rate = np.gradient(res.tau, dt)[stuck]
    v = res.v[stuck]
    if np.std(rate) == 0:
        return 0.0, 50.0
    slope = float(rate @ v / (rate @ rate))
    se = sigma / math.sqrt(float(rate @ rate))
    sigma0 = float(np.clip(1.0 / slope, 0.5, 1e4)) if slope > 0 else 50.0
    return slope / se, sigma0


# ----------------------------------------------------------------------------------------
# the diagnosis


@dataclass
class Diagnosis:
    report: dict
    baseline: Candidate
    final: Candidate
    residual_before: Residuals
    residual_after: Residuals
    candidates: list[Candidate] = field(default_factory=list)


def _accept(new: Candidate, old: Candidate) -> tuple[bool, float, float]:
    """BIC gain on training data, a held-out likelihood-ratio gain penalised like BIC, and a 2 % practical gain."""
    d_bic = new.bic - old.bic
    dk = max(new.k - old.k, 1)
    ho_gain = new.n_test * math.log(old.rss_test / max(new.rss_test, 1e-300)) - dk * math.log(new.n_test)
    relevant = new.rss_test < (1.0 - MIN_RELATIVE_GAIN) * old.rss_test
    return (d_bic < -BIC_MARGIN and ho_gain > BIC_MARGIN and relevant), d_bic, ho_gain


def _effect_params(effect: Effect, values: Mapping[str, float]) -> dict[str, float]:
    out = {p.name: float(values[p.name]) for p in effect.parameters}
    if effect.name == "cogging":
        out["harmonic"] = int(round(out["harmonic"]))
        if out["amplitude"] < 0:
            out["amplitude"], out["phase"] = -out["amplitude"], out["phase"] + math.pi
        out["phase"] = float((out["phase"] + math.pi) % TWO_PI - math.pi)
    if effect.name == "position_dependent_friction":
        out["knots_rad"] = [round(TWO_PI * i / effect.knots, 4) for i in range(effect.knots)]
    return out


RELATED = {
    "stribeck": ("near_zero_velocity", "stuck", "time", "acceleration"),
    "coulomb_asymmetry": ("direction",),
    "cogging": ("position_periodic", "frequency"),
    "latency": ("input_lag", "acceleration", "reversal"),
    "deadzone": ("reversal", "near_zero_velocity", "direction"),
    "friction_drift": ("time_trend", "time"),
    "lugre": ("stuck", "near_zero_velocity"),
    "position_dependent_friction": ("position_arc", "position_periodic"),
}


def _candidate_effects(names: Sequence[str], recordings: Sequence[Recording]) -> list[Effect]:
    effects = []
    has_temp = any(r.temp_c is not None and np.ptp(r.temp_c) > 0 for r in recordings)
    for name in names:
        effects.append(effect_by_name(name))
        if name == "friction_drift" and has_temp:
            effects.append(effect_by_name(name, driver="temperature"))
    return effects


def diagnose(
    recordings: Sequence[Recording],
    initial: Mapping[str, float] | None = None,
    holdout: float = 0.3,
    effects: Sequence[str] = EFFECT_NAMES,
    log=None,
    workers: int | None = None,
) -> Diagnosis:
    """Diagnose one motor's recordings; see the module docstring for the method."""
    t_start = time.perf_counter()
    say = log or (lambda msg: None)
    workers = min(os.cpu_count() or 1, 2) if workers is None else workers
    recordings = list(recordings)
    if not recordings:
        raise FitError("no recordings to diagnose")
    split = time_split(recordings, holdout)
    sigma = float(np.median([noise_level(r.qd) for r in recordings]))
    dt = float(np.median([r.dt for r in recordings]))
    start = dict(initial) if initial else equation_error_guess([r.slice(0, s[2]) for r, s in zip(recordings, split.train)], CoulombViscous())
    baseline = _score([], [start], split)
    base_vals = {k: baseline.values[k] for k in ("J", "Dc", "Dv")}
    say(f"baseline coulomb_viscous: held-out NRMSE {baseline.nrmse_test:.4f}")
    res0 = residuals(CoulombViscous(), base_vals, split.full)
    ee = _ee_data([r.slice(a, b) for r, a, b in split.train], sigma)
    mismatch = locate(res0, sigma, dt)
    cov = coverage(recordings, sigma)

    full_base = OutputErrorProblem(CoulombViscous(), split.full, ["J", "Dc", "Dv"], {})
    nominal_jac = full_base.residuals(base_vals)[1]
    base_sim = res0.sim  # the same free run of the baseline over all data
    tested, not_tested, fitted = [], [], []
    by_name: dict[str, Candidate] = {}
    # plan: testability, then starting points for every testable candidate
    jobs: list[tuple[Effect, list[dict], int, int, float]] = []
    lugre_job = None
    for effect in _candidate_effects(effects, recordings):
        ok, why, snr = testability(effect, base_vals, split, sigma, cov, nominal_jac, base_sim)
        if not ok:
            not_tested.append({"effect": effect.name, "reason": why, **({"variant": effect.driver} if hasattr(effect, "driver") else {})})
            continue
        starts = _starts(effect, base_vals, ee)
        if effect.name == "lugre":
            tstat, sigma0 = _presliding_evidence(res0, sigma, dt, base_vals["Dc"])
            if tstat < 6.0:
                tested.append({"effect": "lugre", "accepted": False,
                               "reason": f"no pre-sliding motion while stuck (t = {tstat:.1f} < 6); not fitted"})
            else:
                lugre_job = (effect, starts, sigma0, snr)
            continue
        if effect.name == "latency":
            d0 = starts[0]["delay"] if starts else 0.0
            effect = type(effect)(max(0.0, d0 - 0.004), d0 + 0.004)
            starts = [{**st, "delay": min(max(st["delay"] + dd, effect.min_delay), effect.max_delay)}
                      for st in starts[:1] + [{**base_vals, "delay": d0}] for dd in (-0.001, 0.0, 0.001)]
        # one fit from the best screened start where the equation-error scan already pins the
        # nonlinear parameter (harmonic, knot profile); two elsewhere
        single = effect.name in ("position_dependent_friction", "cogging")
        jobs.append((effect, starts, 1 if single else 2, 40 if single else 100, snr))

    def record(cand: Candidate, snr: float) -> None:
        effect = cand.effects[0]
        accepted, d_bic, ho_gain = _accept(cand, baseline)
        say(f"  {cand.name:<30} held-out NRMSE {cand.nrmse_test:.4f}  dBIC {d_bic:9.1f}  held-out gain {ho_gain:9.1f}"
            f"{'  accepted' if accepted else ''}  ({cand.fit_time_s:.1f} s, {cand.iterations} it)")
        fitted.append(cand)
        by_name[effect.name] = cand
        tested.append({"effect": effect.name, "accepted": accepted, "heldout_nrmse": cand.nrmse_test,
                       "delta_bic": d_bic, "heldout_gain": ho_gain, "snr_typical": snr,
                       **({"variant": effect.driver} if hasattr(effect, "driver") else {})})
        cand.accepted = accepted  # type: ignore[attr-defined]

    for cand, job in zip(_run_jobs(jobs, split, workers), jobs):
        record(cand, job[4])
    if lugre_job is not None:  # started from the Stribeck fit, so it runs after the others
        effect, starts, sigma0, snr = lugre_job
        if "stribeck" in by_name:
            sv = by_name["stribeck"].values
            starts = [{**sv, "Fs": sv["Ds"], "vs": sv["ws"], "sigma0": s0}
                      for s0 in (sigma0, 0.5 * sigma0, 2 * sigma0)] + starts
        record(_score([effect], starts, split, n_fit=1, max_iter=30, tol=CANDIDATE_TOL), snr)

    # greedy forward selection among accepted single effects
    singles = sorted([c for c in fitted if getattr(c, "accepted", False)], key=lambda c: c.rss_test)
    current = baseline
    chosen: list[Candidate] = []
    steps: list[tuple[Candidate, Candidate]] = []
    for cand in singles:
        if len(chosen) >= MAX_EFFECTS:
            break
        if not chosen:
            combo = cand
        else:
            names = {e.name for e in current.effects}
            if cand.effects[0].name in names or any(set(cand.effects[0].replaces) & set(e.replaces) for e in current.effects):
                continue
            effs = list(current.effects) + list(cand.effects)
            start = {**current.values, **{k: v for k, v in cand.values.items() if k not in current.values}}
            combo = _score(effs, [start], split, n_fit=1, tol=CANDIDATE_TOL)
        ok, _, _ = _accept(combo, current)
        if ok:
            steps.append((current, combo))
            chosen.append(cand)
            current = combo
    final = current
    final_model = _model(final.effects)
    res1 = residuals(final_model, final.values, split.full) if final.effects else res0

    # verdict
    def excess(c: Candidate) -> float:
        return c.rss_test / c.n_test / sigma**2 - 1.0

    ex0, ex1 = excess(baseline), excess(final)
    wt0 = whiteness(res0.free_run[res0.w])
    structured0 = ex0 > STRUCTURED_EXCESS or wt0["ljung_box_p"] < 1e-6
    remaining = locate(res1, sigma, dt) if final.effects else mismatch
    if not final.effects:
        verdict = "unexplained" if structured0 else "no_missing_physics"
    else:
        verdict = "explained" if ex1 < max(EXPLAINED_EXCESS, 0.3 * ex0) else "unexplained"

    findings, partial = [], []
    for before, after in steps:
        effect = after.effects[-1]
        related = [m for m in mismatch if m["kind"] in RELATED.get(effect.name, ())]
        where = "; ".join(f"{m['kind']}: {m.get('detail', '')}" for m in related) or "no single located region"
        _, d_bic, ho_gain = _accept(after, before)
        entry = {
            "effect": effect.name,
            "params": _effect_params(effect, after.values),
            "nominal_params": {k: after.values[k] for k in ("J", "Dc", "Dv") if k in after.values},
            "heldout_nrmse_before": before.nrmse_test,
            "heldout_nrmse_after": after.nrmse_test,
            "evidence": (f"held-out NRMSE {before.nrmse_test:.4f} -> {after.nrmse_test:.4f}, training dBIC {d_bic:.0f}, "
                         f"held-out log-likelihood gain {ho_gain:.0f} (BIC-penalised); located: {where}"),
            "mjcf": effect.mjcf,
        }
        if hasattr(effect, "driver"):
            entry["variant"] = effect.driver
        (findings if verdict == "explained" else partial).append(entry)
    report = {
        "schema": "ballbot-sysid/diagnosis/1",
        "verdict": verdict,
        "baseline": {"model": "coulomb_viscous", "params": base_vals, "heldout_nrmse": baseline.nrmse_test},
        "final_model": {"model": final.name, "params": final.values, "heldout_nrmse": final.nrmse_test},
        "noise_qd": sigma,
        "excess_variance": {"baseline": ex0, "final": ex1},
        "mismatch": mismatch if verdict != "unexplained" or not final.effects else remaining,
        "mismatch_baseline": mismatch,
        "findings": findings,
        "partial": partial,
        "tested": tested,
        "not_tested": not_tested,
        "coverage": cov,
        "holdout_fraction": holdout,
        "time_s": time.perf_counter() - t_start,
    }
    return Diagnosis(report, baseline, final, res0, res1, fitted)
