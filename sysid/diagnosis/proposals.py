"""Proposals for physics outside the candidate list: a sparse regression of the residual torque.

When no candidate effect explains the baseline's residual, :func:`propose` says what the
missing term looks like. The one-step residual torque ``Residuals.torque`` (J/h times measured
minus one-step-predicted velocity [N m], i.e. the torque the model lacks on its drive side) is
regressed on a fixed library of physically named terms evaluated at the measured state:

- nominal, always in the model and never proposed: sign(qd), qd and tau. While the wheel moves,
  J*qdd = tau - friction, so tau with sign(qd) and qd spans an inertia (or torque-constant)
  error; a term that merely re-fits the baseline is therefore not credited;
- proposable: a constant offset, |tau|*sign(qd), qd*|qd|, sign(qd)*|qd|^a, sign(qd)*exp(-|qd|/w),
  sin/cos(k*q) and sign(qd)*sin/cos(k*q) (k limited by the angle coverage), (T - 25)*sign(qd),
  t*sign(qd), dtau/dt, and sin/cos(2*pi*f*t) at the peaks of the Welch spectrum of the training
  residual torque (a narrow peak, refined on a fine grid, is the only frequency choice made).

The state is taken over each step: velocity is the mean of the measured velocities at both ends
of the step (``res.v`` at its end), angle and time at the middle, the command of the step. The
mid-step velocity matters: evaluated at the step's end, a fast chirp prefers |qd|^1.5 to a true
qd*|qd| drag.

Samples: moving samples (``Residuals.moving`` and ``w``) whose mid-step speed is at least twice
the moving threshold: a stuck wheel's residual says nothing about friction-like terms, and just
above the threshold the selection on noisy velocities biases the residual (a spurious
Stribeck-like term of ~1 % held-out gain on clean chirps without the margin). The one-step
residual's noise is a difference of two velocity samples (std ~ sqrt(2)*J/h*sigma_qd, blue), so
target and library columns are both smoothed by the same centred moving average of ``SMOOTH_S``
(shortened to ``MAX_PHASE / f`` for a detected frequency f): the noise telescopes to
(n[k+L] - n[k])/L, and the coefficients stay unbiased because the same linear operator acts on
both sides. Windows are cut at the ends of each run of usable samples, at recording boundaries
and at the train/held-out boundary (no held-out sample leaks into a training row), and rows are
weighted by (window length / full length)^2, the inverse of their noise variance. Measured on
simulated recordings (ramp, sigma_qd 0.03 rad/s, 0.002*qd*|qd| drag): every window finds the
term and its coefficient; the window sets how much of the held-out energy is noise, i.e. the
gain: 3 % unsmoothed, 46 % at 10 ms, 80 % at 20 ms, 95 % at 50 ms, 99 % at 100 ms; 50 ms keeps
angle harmonics up to ~10 Hz at speed (the first null of the average is at 20 Hz). Dropping
windows that touch a run's end instead of shortening them loses the short braking phases that
alone separate |tau|*sign(qd) from tau. The free-run
residual is not regressed: it integrates the missing torque through the stick-slip dynamics,
so it is not linear in the coefficients.

Fit: the nominal columns are projected out on the training rows, the other columns scaled to
unit RMS (standardised; columns with less than 0.1 % of their RMS left are untestable and
dropped: e.g. |tau|*sign(qd) equals tau unless the command opposes the motion), and
scikit-learn's ``OrthogonalMatchingPursuitCV`` (five contiguous time folds of the training rows)
picks how many columns to keep, at most ``max_terms``, in order of entry; a sin/cos pair enters
together. Coefficients are least squares on the training rows with the
nominal terms. SINDy (pysindy) is not needed: the library is fixed and linear in its
coefficients, so its sequentially thresholded least squares reduces to this sparse regression.

Held-out gain: E(S) is the weighted mean square of the smoothed target on the held-out rows
after subtracting the terms S with coefficients fitted on the training rows only; E0 =
E(nominal). In the order of entry, term j's gain is (E(S_before) - E(S_before + j)) / E0, the
fraction of the held-out residual energy it removes on top of the terms entered before it
(``heldout_energy_before`` / ``after`` are these two energies [N^2 m^2]); a term whose gain
is not positive is skipped, so gains add up to the total fraction removed (<= 1).
``train_r2`` is the same fraction on the training rows. Proposals are ranked by gain.

Coefficients are in the units of the command: the fitted tau coefficient c equals J_base/J - 1
(the baseline's inertia error scales every missing torque by 1 + c), so every coefficient is
divided by 1 + c. The sign is that of a torque added to the drive: a quadratic drag comes out
as a negative coefficient on qd*|qd|.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from scipy import signal
from sklearn.linear_model import OrthogonalMatchingPursuitCV, orthogonal_mp
from sklearn.model_selection import KFold

from sysid.diagnosis.residuals import Residuals

SMOOTH_S = 0.05  # moving-average window of target and library [s]
MAX_PHASE = 0.35  # window times the highest proposed frequency, at most (MA response >= 0.8)
STRIBECK_W = (0.05, 0.2, 0.5, 1.0, 2.0)  # Stribeck velocities [rad/s]
POWERS = (0.5, 1.5)
MAX_HARMONIC = 24
MAX_FREQUENCIES = 3
PEAK_RATIO = 20.0  # Welch peak over the local median of the spectrum
MIN_FREQ_HZ = 0.5
MIN_ROWS = 200
MOVING_MARGIN = 2.0  # rows need twice the moving threshold: selecting on noisy velocities biases slow samples
N_NOMINAL, TAU = 3, 2  # the nominal columns come first; tau is the third
MIN_INDEPENDENT = 1e-3  # RMS of a column left after projecting out the nominal terms, relative


@dataclass(frozen=True)
class Term:
    """One library column: a name, its physics and the units of its coefficient."""

    name: str
    physics: str
    units: str
    values: np.ndarray
    group: str = ""  # sin/cos pairs share a group and are proposed together
    harmonic: int | None = None  # cycles per revolution of an angle-periodic pair
    freq_hz: float | None = None  # frequency of a time-periodic pair


@dataclass(frozen=True)
class Smoother:
    """Centred moving average restricted to runs of usable samples; the same operator for every column."""

    idx: np.ndarray  # usable samples (the regression rows)
    lo: np.ndarray  # first sample of each row's window
    hi: np.ndarray  # last sample of each row's window
    weight: np.ndarray  # (window length / full length)^2: inverse variance of the telescoped noise

    def __call__(self, x: np.ndarray) -> np.ndarray:
        c = np.concatenate([[0.0], np.cumsum(np.asarray(x, float))])
        return (c[self.hi + 1] - c[self.lo]) / (self.hi - self.lo + 1)


def _smoother(res: Residuals, ok: np.ndarray, train: np.ndarray, dt: float, n: int) -> Smoother:
    """Windows of up to ``n`` samples inside one run of ``ok`` samples, one recording and one side of the split."""
    step = np.diff(res.t, prepend=res.t[0] - dt)
    new = ~np.roll(ok, 1) | (step <= 0) | (step > 1.5 * dt) | (train != np.roll(train, 1))
    new[0] = True
    run = np.cumsum(new & ok)
    idx = np.flatnonzero(ok)
    r = run[idx]
    first = np.r_[True, r[1:] != r[:-1]]
    start = np.maximum.accumulate(np.where(first, idx, 0))
    last = np.r_[r[1:] != r[:-1], True]
    end = np.minimum.accumulate(np.where(last, idx, idx[-1] if idx.size else 0)[::-1])[::-1]
    h = n // 2
    lo, hi = np.maximum(idx - h, start), np.minimum(idx + h, end)
    return Smoother(idx, lo, hi, ((hi - lo + 1) / (2 * h + 1)) ** 2)


@dataclass(frozen=True)
class State:
    """Measured state over each step: mid-step velocity [rad/s], angle [rad], time [s], command [N m]."""

    v: np.ndarray
    q: np.ndarray
    t: np.ndarray
    tau: np.ndarray


def _state(res: Residuals, dt: float) -> State:
    """The missing torque acts over the step, so velocity, angle and time are taken at its middle."""
    step = np.diff(res.t, prepend=res.t[0] - dt)
    first = (step <= 0) | (step > 1.5 * dt)  # a recording starts: no earlier velocity
    first[0] = True
    v_prev = np.where(first, res.v, np.roll(res.v, 1))  # res.v[k - 1] is the velocity at the step's start
    v = 0.5 * (res.v + v_prev)
    return State(v=v, q=res.q, t=res.t - 0.5 * dt, tau=res.tau)  # Residuals.q is already the mid-step angle


def _frequencies(res: Residuals, train: np.ndarray, rows: np.ndarray, dt: float) -> list[float]:
    """Narrow peaks of the Welch spectrum of the training residual torque, refined [Hz]."""
    tr = np.flatnonzero(train)
    if tr.size < 1024:
        return []
    e = np.where(rows[tr], res.torque[tr], 0.0)
    f, pxx = signal.welch(e - e.mean(), fs=1.0 / dt, nperseg=1024)
    floor = np.array([np.median(pxx[max(i - 25, 1) : i + 26]) for i in range(f.size)])
    peaks, _ = signal.find_peaks(pxx, height=PEAK_RATIO * floor)
    peaks = sorted((p for p in peaks if MIN_FREQ_HZ < f[p] < 0.4 / dt), key=lambda p: -pxx[p] / floor[p])
    sel = rows & train
    t, r = res.t[sel], res.torque[sel] - res.torque[sel].mean()
    out = []
    for p in peaks[:MAX_FREQUENCIES]:
        f0, width = f[p], f[1] - f[0]
        for _ in range(3):  # three passes, each 40x finer
            grid = np.linspace(f0 - width, f0 + width, 81)
            f0 = float(grid[int(np.argmax(np.abs(np.exp(-2j * np.pi * grid[:, None] * t[None, :]) @ r)))])
            width /= 40.0
        out.append(f0)
    return out


def _harmonics(x: State, rows: np.ndarray, dt: float) -> list[int]:
    """Angle harmonics with at least two cycles covered and no aliasing within a sample."""
    if not np.any(rows):
        return []
    span = float(np.ptp(x.q[rows]))
    vmax = float(np.max(np.abs(x.v[rows])))
    return [k for k in range(1, MAX_HARMONIC + 1) if k * span >= 4 * math.pi and k * vmax * dt < math.pi / 2]


def _nominal(x: State, s: np.ndarray) -> list[Term]:
    """Terms the baseline already has (tau spans an inertia error while moving); never proposed."""
    return [
        Term("sign(qd)", "Coulomb friction (re-fit of the baseline)", "N m", s, "sign(qd)"),
        Term("qd", "viscous friction (re-fit of the baseline)", "N m s/rad", x.v, "qd"),
        Term("tau", "torque-constant or inertia error (re-fit of the baseline)", "1", x.tau, "tau"),
    ]


def _library(
    x: State,
    s: np.ndarray,
    temp: np.ndarray | None,
    dt: float,
    v_min: float,
    harmonics: Sequence[int],
    freqs: Sequence[float],
) -> list[Term]:
    """Proposable columns at the measured state; ``v_min`` is the moving threshold [rad/s]."""
    v, av, q, tau = x.v, np.abs(x.v), x.q, x.tau
    terms = [
        Term("1", "constant torque offset (command or sensor bias)", "N m", np.ones_like(v), "1"),
        Term("|tau|*sign(qd)", "load-dependent friction (rises with the transmitted torque)", "1", np.abs(tau) * s, ""),
        Term("qd*|qd|", "quadratic (aerodynamic or fluid) drag", "N m s^2/rad^2", v * av, ""),
    ]
    terms += [
        Term(f"sign(qd)*|qd|^{a:g}", f"friction growing as speed^{a:g}", f"N m (s/rad)^{a:g}", s * av**a, "")
        for a in POWERS
    ]
    terms += [
        Term(
            f"sign(qd)*exp(-|qd|/{w:g})", "Stribeck-like friction that falls with speed", "N m", s * np.exp(-av / w), ""
        )
        for w in STRIBECK_W
        if w >= v_min  # narrower ones would live only at the edge of the moving samples
    ]
    for k in harmonics:
        sk, ck = np.sin(k * q), np.cos(k * q)
        cog, pdf = f"cogging, {k} cycles/rev", f"position-dependent friction, {k} cycles/rev"
        terms += [
            Term(f"sin({k}*q)", cog, "N m", sk, f"{k}q", harmonic=k),
            Term(f"cos({k}*q)", cog, "N m", ck, f"{k}q", harmonic=k),
            Term(f"sign(qd)*sin({k}*q)", pdf, "N m", s * sk, f"{k}qs", harmonic=k),
            Term(f"sign(qd)*cos({k}*q)", pdf, "N m", s * ck, f"{k}qs", harmonic=k),
        ]
    if temp is not None and np.ptp(temp[np.abs(v) > v_min]) > 0.5:
        terms.append(Term("(T-25)*sign(qd)", "temperature-dependent friction", "N m/K", (temp - 25.0) * s, ""))
    terms.append(Term("t*sign(qd)", "friction drift in time (wear, warm-up)", "N m/s", x.t * s, ""))
    dtau = np.gradient(tau, dt) if tau.size > 1 else np.zeros_like(tau)
    terms.append(Term("dtau/dt", "command latency (coefficient ~ -delay)", "s", dtau, ""))
    for f in freqs:
        arg, phys = 2 * math.pi * f * x.t, f"time-periodic disturbance at {f:.2f} Hz"
        terms += [
            Term(f"sin(2*pi*{f:.2f}*t)", phys, "N m", np.sin(arg), f"{f}Hz", freq_hz=f),
            Term(f"cos(2*pi*{f:.2f}*t)", phys, "N m", np.cos(arg), f"{f}Hz", freq_hz=f),
        ]
    return [t if t.group else Term(t.name, t.physics, t.units, t.values, t.name) for t in terms]


def _energy(
    y: np.ndarray, X: np.ndarray, w: np.ndarray, train: np.ndarray, cols: Sequence[int]
) -> tuple[float, float, np.ndarray]:
    """Least squares of y on X[:, cols] over ``train`` (rows scaled by sqrt(w)); weighted mean squares, coefficients."""
    A = X[:, list(cols)]
    coef, *_ = np.linalg.lstsq(A[train], y[train], rcond=None)
    e2 = (y - A @ coef) ** 2
    return float(np.sum(e2[train]) / np.sum(w[train])), float(np.sum(e2[~train]) / np.sum(w[~train])), coef


def _select(y: np.ndarray, X: np.ndarray, train: np.ndarray, groups: list[str], max_terms: int) -> list[str]:
    """Groups chosen by orthogonal matching pursuit on the training rows, in order of entry."""
    N, L = X[train, :N_NOMINAL], X[train, N_NOMINAL:]
    B, *_ = np.linalg.lstsq(N, np.column_stack([y[train], L]), rcond=None)
    P = np.column_stack([y[train], L]) - N @ B
    yp, Lp = P[:, 0], P[:, 1:]
    scale = np.sqrt(np.mean(Lp**2, axis=0))
    raw = np.sqrt(np.mean(L**2, axis=0))
    keep = np.flatnonzero(scale > MIN_INDEPENDENT * np.maximum(raw, 1e-300))
    if keep.size == 0 or yp.size < 10:
        return []
    Z = Lp[:, keep] / scale[keep]
    n_max = min(max_terms, keep.size)
    cv = OrthogonalMatchingPursuitCV(fit_intercept=False, max_iter=n_max, cv=KFold(5)).fit(Z, yp)
    path = orthogonal_mp(Z, yp, n_nonzero_coefs=cv.n_nonzero_coefs_, return_path=True).reshape(keep.size, -1)
    order: list[str] = []
    for step in range(path.shape[1]):
        for i in np.flatnonzero(path[:, step]):
            g = groups[N_NOMINAL + keep[i]]
            if g not in order:
                order.append(g)
    return order[:max_terms]


def propose(
    res: Residuals, train: np.ndarray, temp: np.ndarray | None = None, dt: float | None = None, max_terms: int = 4
) -> list[dict]:
    """Ranked proposals for the missing torque term; see the module docstring for the method.

    ``train`` marks training samples (held out: the other samples of ``res.w``); ``temp`` is the
    winding temperature [degC] per sample; ``dt`` the sample period [s] (default: median step).
    """
    train = np.asarray(train, bool)
    if train.shape != res.t.shape or (temp is not None and np.shape(temp) != res.t.shape):
        raise ValueError("train and temp need one value per residual sample")
    if dt is None:
        steps = np.diff(res.t)
        dt = float(np.median(steps[steps > 0])) if np.any(steps > 0) else 0.002
    moving = res.moving & res.w
    if np.count_nonzero(moving) < 2 * MIN_ROWS:
        return []
    freqs = _frequencies(res, train, moving, dt)
    window = min([SMOOTH_S] + [MAX_PHASE / f for f in freqs])  # keeps the MA response at f above 0.8
    x = _state(res, dt)
    v_thr = float(np.min(np.abs(res.v[moving])))  # the moving threshold, >= 5x the velocity noise
    usable = moving & (np.abs(x.v) >= MOVING_MARGIN * v_thr)
    if np.count_nonzero(usable) < 2 * MIN_ROWS:
        return []
    sm = _smoother(res, usable, train, dt, max(int(round(window / dt)), 1))
    tr = train[sm.idx]
    if np.count_nonzero(tr) < MIN_ROWS or np.count_nonzero(~tr) < MIN_ROWS:
        return []
    s = np.sign(x.v)
    terms = _nominal(x, s) + _library(x, s, temp, dt, v_thr, _harmonics(x, usable, dt), freqs)
    root = np.sqrt(sm.weight)[:, None]
    X = np.column_stack([sm(t.values) for t in terms]) * root
    y = sm(res.torque) * root[:, 0]
    groups = [t.group for t in terms]
    chosen = _select(y, X, tr, groups, max_terms)
    return _rank(y, X, sm.weight, tr, terms, chosen)


def _cols(groups: list[str], chosen: Sequence[str]) -> list[int]:
    return list(range(N_NOMINAL)) + [i for i, g in enumerate(groups) if i >= N_NOMINAL and g in chosen]


def _rank(
    y: np.ndarray, X: np.ndarray, w: np.ndarray, tr: np.ndarray, terms: list[Term], order: list[str]
) -> list[dict]:
    """Forward held-out gains in the order of entry; a group that does not lower the held-out energy is skipped."""
    groups = [t.group for t in terms]
    train0, e0, _ = _energy(y, X, w, tr, range(N_NOMINAL))
    kept: list[str] = []
    steps: dict[str, tuple[float, float, float, float]] = {}
    train_prev, e_prev = train0, e0
    for g in order:
        train_new, e_new, _ = _energy(y, X, w, tr, _cols(groups, kept + [g]))
        if e_new < e_prev:
            steps[g] = ((e_prev - e_new) / e0, (train_prev - train_new) / train0, e_prev, e_new)
            kept.append(g)
            train_prev, e_prev = train_new, e_new
    if not kept:
        return []
    cols = _cols(groups, kept)
    coef = _energy(y, X, w, tr, cols)[2]
    scale = float(np.clip(1.0 + coef[cols.index(TAU)], 0.5, 2.0))  # 1 + the tau coefficient: J_base/J
    fitted = {terms[c].name: coef[i] / scale for i, c in enumerate(cols)}
    out = [_proposal([t for t in terms if t.group == g], fitted, steps[g]) for g in kept]
    return sorted(out, key=lambda p: -p["heldout_gain"])


def _proposal(members: list[Term], fitted: dict, step: tuple[float, float, float, float]) -> dict:
    """One proposal; a sin/cos pair becomes amplitude and phase of sin(. + phase)."""
    first = members[0]
    out: dict = {"term": first.name, "physics": first.physics, "units": first.units}
    if len(members) == 2:
        a, b = fitted[members[0].name], fitted[members[1].name]  # a*sin(x) + b*cos(x)
        out["term"] = first.name[:-1] + "+phase)"
        out["coefficient"] = float(math.hypot(a, b))
        out["phase"] = float(math.atan2(b, a))  # [rad]
        if first.freq_hz is not None:
            out["freq_hz"] = first.freq_hz
        if first.harmonic is not None:
            out["harmonic"] = first.harmonic
    else:
        out["coefficient"] = float(fitted[first.name])
    gain, train_gain, before, after = step
    out.update(
        train_r2=float(train_gain),
        heldout_gain=float(gain),
        heldout_energy_before=float(before),
        heldout_energy_after=float(after),
    )
    return out
