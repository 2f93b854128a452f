"""Fitting robot effects to prediction errors: least squares over restarts, finite differences in one batched rollout.

The residual vector is every predicted-minus-recorded signal sample of the training restarts,
each signal group divided by its scale (so tilt, gyro, wheel rates, yaw and position weigh the
same), over sqrt of its sample count. The Jacobian is taken by forward differences: the model
and path at each perturbed parameter go into one ``mujoco.rollout`` batch. Intervals: the
restart-clustered sandwich covariance (restarts are independent, samples within one are not).
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass

import mujoco
import numpy as np
from scipy.optimize import least_squares

from robot_sysid.diagnosis.effects import RobotEffect, apply_effects
from robot_sysid.diagnosis.predict import Prediction, RestModel, Windows, predict
from robot_sysid.recording import RobotRecording

FIT_ITERATIONS = 8  # residual evaluations at most per fit (each iteration adds one Jacobian)
FD_STEP = 0.02  # forward-difference step, in units of each parameter's typical size
# a finding whose doubled deviation from nominal costs less than this fraction of what the deviation gained
# predicts the same beyond it: the recording bounds the value from one side only
SATURATION_FRACTION = 0.05


SCALE_FLOORS = {"tilt": 2e-3, "yaw": 5e-3, "gyro": 5e-3, "wheel_rate": 0.05, "position": 5e-3}


@dataclass(frozen=True)
class Scales:
    """Per-signal component scale [signal units]: the spread of each recorded component (floored), and whether
    the component is informative (its recorded spread above the floor: not a constant or dead column)."""

    values: dict[str, np.ndarray]
    informative: dict[str, np.ndarray] | None = None

    @classmethod
    def from_prediction(cls, p: Prediction) -> Scales:
        out, informative = {}, {}
        for s, x in p.measured.items():
            spread = np.std(x.reshape(-1, x.shape[-1]), axis=0)
            out[s] = np.maximum(spread, SCALE_FLOORS[s])
            informative[s] = spread > SCALE_FLOORS[s]
        return cls(out, informative)


def signal_errors(p: Prediction, scales: Scales, mask: np.ndarray | None = None) -> dict[str, float]:
    """NRMSE [-] per signal group over the (masked) restarts: rms error / scale."""
    out = {}
    for s, r in p.residual.items():
        rr = r if mask is None else r[np.asarray(mask, bool)]
        out[s] = float(np.sqrt(np.mean((rr / scales.values[s]) ** 2))) if rr.size else float("nan")
    return out


def cost(p: Prediction, scales: Scales, mask: np.ndarray | None = None) -> float:
    """The mean over signal groups of NRMSE^2 [-] (the fit's objective per sample)."""
    e = signal_errors(p, scales, mask)
    return float(np.mean([v**2 for v in e.values()]))


def group_cost(p: Prediction, scales: Scales, groups: Sequence[str], mask: np.ndarray | None = None) -> float:
    """The mean over ``groups`` (those the prediction has) of NRMSE^2 [-] over their informative components
    only (a component at its scale floor, a constant column, is left out); NaN when none is informative."""
    parts = []
    for s in groups:
        if s not in p.residual:
            continue
        keep = np.ones(p.residual[s].shape[-1], bool) if scales.informative is None else scales.informative[s]
        rr = p.residual[s] if mask is None else p.residual[s][np.asarray(mask, bool)]
        if keep.any() and rr.size:
            parts.append(float(np.mean((rr[..., keep] / scales.values[s][keep]) ** 2)))
    return float(np.mean(parts)) if parts else float("nan")


def window_costs(p: Prediction, scales: Scales) -> np.ndarray:
    """Per restart, the mean over signal groups of its normalised mean-square error (nw,)."""
    parts = [np.mean((r / scales.values[s]) ** 2, axis=(1, 2)) for s, r in p.residual.items()]
    return np.mean(parts, axis=0)


def residual_vector(p: Prediction, scales: Scales) -> np.ndarray:
    """All normalised residuals, signal groups weighted equally; shape (nw, per-window count)."""
    n = len(p.residual)
    blocks = [(r / scales.values[s]).reshape(r.shape[0], -1) / np.sqrt(r[0].size * n) for s, r in p.residual.items()]
    return np.concatenate(blocks, axis=1)


@dataclass
class EffectFit:
    """Fitted values of a set of effects (physical units), with intervals, on the training restarts."""

    effects: tuple[RobotEffect, ...]
    values: dict[str, dict[str, float]]
    ci95: dict[str, dict[str, list[float]]]
    train_cost: float
    nfev: int
    success: bool


def _unpack(effects: Sequence[RobotEffect], x: np.ndarray) -> dict[str, dict[str, float]]:
    out, i = {}, 0
    for e in effects:
        out[e.name] = {p.name: float(x[i + k]) for k, p in enumerate(e.params)}
        i += len(e.params)
    return out


def fit_effects(
    rm: RestModel,
    rec: RobotRecording,
    windows: Windows,
    scales: Scales,
    effects: tuple[RobotEffect, ...],
    start: Mapping[str, Mapping[str, float]] | None = None,
    base: tuple[mujoco.MjModel, object] | None = None,
    iterations: int = FIT_ITERATIONS,
    nthread: int = 2,
) -> EffectFit:
    """Fit the parameters of ``effects`` jointly on ``windows`` (start: nominal, or ``start``)."""
    params = [p for e in effects for p in e.params]
    x0 = []
    for e in effects:
        nom = (start or {}).get(e.name) or e.nominal(rm.m, rm.idx)
        x0.extend(float(nom[p.name]) for p in e.params)
    lo = np.array([p.lower for p in params])
    hi = np.array([p.upper for p in params])
    typ = np.array([p.scale for p in params])
    # strictly inside the bounds: the trust-region reflective method cannot leave a bound it starts on
    x0 = np.clip(np.array(x0), lo + 0.05 * typ, hi - 0.05 * typ)
    m_base = base[0] if base else rm.m
    path_base = base[1] if base else None
    cache: dict[bytes, np.ndarray] = {}

    def run(xs: list[np.ndarray]) -> list[np.ndarray]:
        todo = [x for x in xs if x.tobytes() not in cache]
        if todo:
            mp = [apply_effects(m_base, rm.idx, effects, _unpack(effects, x), path_base) for x in todo]
            preds = predict(rm, [a for a, _ in mp], [b for _, b in mp], rec, windows, nthread=nthread)
            for x, p in zip(todo, preds, strict=True):
                cache[x.tobytes()] = residual_vector(p, scales)
        return [cache[x.tobytes()] for x in xs]

    def fun(x: np.ndarray) -> np.ndarray:
        return run([x])[0].ravel()

    def steps(x: np.ndarray) -> np.ndarray:
        h = FD_STEP * typ
        return np.where(x + h > hi, -h, h)

    def jac(x: np.ndarray) -> np.ndarray:
        h = steps(x)
        r = run(perturbed(x, h))
        f0 = r[0].ravel()
        return np.stack([(r[i + 1].ravel() - f0) / h[i] for i in range(len(x))], axis=1)

    res = least_squares(
        fun, x0, jac=jac, bounds=(lo, hi), x_scale=typ, method="trf", max_nfev=iterations, xtol=1e-4, ftol=1e-5
    )
    x = res.x
    ci = _intervals(run, x, steps(x), lo, hi)
    return EffectFit(
        effects=effects,
        values=_unpack(effects, x),
        ci95={e.name: {p.name: ci[i] for i, p in enumerate(e.params, start=_offset(effects, e))} for e in effects},
        train_cost=float(np.sum(res.fun**2) / len(windows.start)),
        nfev=int(res.nfev),
        success=bool(res.status > 0),
    )


def perturbed(x: np.ndarray, h: np.ndarray) -> list[np.ndarray]:
    """``x`` and the forward-difference points ``x + h_i e_i``."""
    xs = [x]
    for i in range(len(x)):
        xi = x.copy()
        xi[i] += h[i]
        xs.append(xi)
    return xs


def _offset(effects: Sequence[RobotEffect], target: RobotEffect) -> int:
    i = 0
    for e in effects:
        if e is target:
            return i
        i += len(e.params)
    raise KeyError(target.name)


def _intervals(run, x: np.ndarray, h: np.ndarray, lo: np.ndarray, hi: np.ndarray) -> list[list[float]]:
    """95 % intervals from the restart-clustered sandwich covariance at ``x``."""
    r = run(perturbed(x, h))
    f0 = r[0]  # (nw, m)
    J = np.stack([(r[i + 1] - f0) / h[i] for i in range(len(x))], axis=2)  # (nw, m, p)
    A = np.einsum("wmi,wmj->ij", J, J)
    g = np.einsum("wmi,wm->wi", J, f0)
    B = g.T @ g
    try:
        Ai = np.linalg.pinv(A)
        cov = Ai @ B @ Ai
        half = 1.96 * np.sqrt(np.clip(np.diag(cov), 0.0, None))
    except np.linalg.LinAlgError:
        half = np.full(len(x), np.inf)
    return [[float(max(lo[i], x[i] - half[i])), float(min(hi[i], x[i] + half[i]))] for i in range(len(x))]


PROFILE_FRACTIONS = (0.25, 0.5, 0.75)  # of a finding's deviation from nominal, where a one-sided bound is sought
MIN_GAINED = 0.01  # a deviation judged one-sided must lower the training cost by this fraction of the fit's cost


def one_sided_bounds(
    rm: RestModel,
    rec: RobotRecording,
    windows: Windows,
    scales: Scales,
    fit: EffectFit,
    base: tuple[mujoco.MjModel, object],
    nthread: int = 2,
) -> dict[str, dict[str, dict[str, float | str]]]:
    """Parameters the recording bounds from one side only (a limit the robot never reaches beyond the fit).

    For each fitted parameter the training cost is evaluated (one batch) along its deviation d from
    nominal, the others at the fit: at nominal, at :data:`PROFILE_FRACTIONS` of d, and at 2 d (clipped
    to the bounds). When d gained at least :data:`MIN_GAINED` of the fit's cost and 2 d costs less than
    :data:`SATURATION_FRACTION` of what d gained, any value beyond the fit predicts the same: the value is
    bounded from one side only, by the point nearest nominal that is still within that fraction of the
    fit's cost (a lower bound for a deviation upwards).
    Returns ``{effect: {param: {"bound": "lower"|"upper", "value", "cost_nominal", "cost_fit", "cost_doubled"}}}``.
    """
    effects = fit.effects
    x = np.array([fit.values[e.name][p.name] for e in effects for p in e.params])
    nominal = np.array([float(e.nominal(rm.m, rm.idx)[p.name]) for e in effects for p in e.params])
    lo = np.array([p.lower for e in effects for p in e.params])
    hi = np.array([p.upper for e in effects for p in e.params])
    fractions = (0.0, *PROFILE_FRACTIONS, 2.0)
    points = [x]
    for i in range(x.size):
        for f in fractions:
            xi = x.copy()
            xi[i] = np.clip(nominal[i] + f * (x[i] - nominal[i]), lo[i], hi[i])
            points.append(xi)
    mp = [apply_effects(base[0], rm.idx, effects, _unpack(effects, p), base[1]) for p in points]
    preds = predict(rm, [a for a, _ in mp], [b for _, b in mp], rec, windows, nthread=nthread)
    costs = np.array([float(np.sum(residual_vector(pr, scales) ** 2)) for pr in preds])
    out: dict[str, dict[str, dict[str, float | str]]] = {}
    names = [(e.name, p.name) for e in effects for p in e.params]
    nf = len(fractions)
    for i, (effect, param) in enumerate(names):
        row = costs[1 + i * nf : 1 + (i + 1) * nf]  # cost at each fraction
        values = [float(points[1 + i * nf + k][i]) for k in range(nf)]
        c_fit, c_nom, c_dbl = costs[0], row[0], row[-1]
        gained, tol = c_nom - c_fit, SATURATION_FRACTION * (c_nom - c_fit)
        # a deviation that explains next to nothing (a parameter left near nominal) is not judged
        if abs(values[-1] - x[i]) > 1e-12 and gained > MIN_GAINED * c_fit and c_dbl - c_fit < tol:
            inside = [v for v, c in zip(values[1:-1], row[1:-1]) if c - c_fit < tol]
            out.setdefault(effect, {})[param] = {
                "bound": "lower" if x[i] > nominal[i] else "upper",
                "value": inside[0] if inside else float(x[i]),
                "cost_nominal": float(c_nom),
                "cost_fit": float(c_fit),
                "cost_doubled": float(c_dbl),
            }
    return out
