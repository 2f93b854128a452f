"""Starting points of the candidate fits (equation-error least squares on the training part); pre-sliding evidence."""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass

import numpy as np
from scipy import optimize, signal

from sysid.diagnosis.residuals import Residuals
from sysid.diagnosis.thresholds import TWO_PI
from sysid.recording.base import Recording
from tribology import (
    Effect,
)


@dataclass
class EquationErrorData:
    """Equation-error regressors on the moving training samples (Savitzky-Golay derivatives)."""

    qdd: np.ndarray
    qd: np.ndarray
    tau: np.ndarray
    q: np.ndarray
    t: np.ndarray
    temp: np.ndarray
    fine_tau: list  # per recording: (t, tau) for delayed commands


def equation_error_data(recs: Sequence[Recording], sigma: float) -> EquationErrorData:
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
        for key, val in (
            ("qdd", qdd),
            ("qd", qd_s),
            ("tau", tau_c),
            ("q", r.q),
            ("t", r.t),
            ("temp", r.temp_c if r.temp_c is not None else np.full(r.n, 25.0)),
        ):
            cols[key].append(val[m])
        fine.append((r, m))
    return EquationErrorData(**{k: np.concatenate(v) if v else np.zeros(0) for k, v in cols.items()}, fine_tau=fine)


def _delayed_tau(ee: EquationErrorData, d: float) -> np.ndarray:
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


def _load_friction_ee(ee: EquationErrorData) -> dict[str, float]:
    """Bounded least squares of tau = J qdd + Dv qd + Dc sign(qd) + Kl |tau| sign(qd) (linear in J, Dv, Dc, Kl).

    Where the command pushes along the motion |tau| sign(qd) = tau, so Kl is carried
    by the samples where the command opposes it; without them the columns are
    collinear and the bounded solve picks one of the equivalent points.
    """
    sg = np.sign(ee.qd)
    scale = np.array([1e-3, 1e-2, 0.1, 0.1])  # J, Dv, Dc, Kl
    A = np.column_stack([ee.qdd, ee.qd, sg, np.abs(ee.tau) * sg]) * scale
    lo, hi = np.array([1e-6, 1e-7, 0.0, 0.0]), np.array([1.0, 1.0, 5.5, 0.9])
    x = optimize.lsq_linear(A, ee.tau, bounds=(lo / scale, hi / scale)).x * scale
    return {"J": float(x[0]), "Dv": float(x[1]), "Dc": float(x[2]), "Kl": float(x[3])}


def _ee_starts(effect: Effect, ee: EquationErrorData, base: Mapping[str, float]) -> list[dict]:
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
        for _sse, n, coef in sorted(res_best, key=lambda x: x[0])[:3]:
            a, c = coef[3], coef[4]
            out.append(
                {
                    **base,
                    **nominal(coef),
                    "amplitude": float(math.hypot(a, c)),
                    "harmonic": float(n),
                    "phase": float(math.atan2(c, a)),
                }
            )
    elif name == "latency":
        best = min(
            ((_lstsq(core, _delayed_tau(ee, d)), d) for d in np.arange(0.0, effect.max_delay + 1e-9, 0.001)),
            key=lambda x: x[0][1],
        )
        (coef, _), d = best
        out.append({**base, **nominal(coef), "delay": float(d)})
    elif name == "coulomb_asymmetry":
        coef, _ = _lstsq([ee.qdd, ee.qd, (sg > 0).astype(float), -(sg < 0).astype(float)], ee.tau)
        out.append(
            {
                **base,
                "J": max(coef[0], 1e-6),
                "Dv": max(coef[1], 1e-7),
                "Dc_pos": max(coef[2], 0.0),
                "Dc_neg": max(coef[3], 0.0),
            }
        )
    elif name == "deadzone":
        best = min(
            (
                (_lstsq(core, np.sign(ee.tau) * np.maximum(np.abs(ee.tau) - w, 0.0)), w)
                for w in np.arange(0.0, 0.06, 0.0025)
            ),
            key=lambda x: x[0][1],
        )
        (coef, _), w = best
        out.append({**base, **nominal(coef), "width": float(w)})
    elif name == "friction_drift":
        x = ee.t if effect.parameters[0].name == "Dc_rate" else ee.temp - 25.0
        coef, _ = _lstsq(core + [x * sg], ee.tau)
        out.append({**base, **nominal(coef), effect.parameters[0].name: float(coef[3])})
    elif name == "load_dependent_friction":
        out.append({**base, **_load_friction_ee(ee)})
    elif name == "position_dependent_friction":
        k = effect.knots
        xk = np.mod(ee.q, TWO_PI) / TWO_PI * k
        hats = [np.maximum(0.0, 1.0 - np.abs(xk - i - k * np.floor((xk - i) / k + 0.5))) * sg for i in range(k)]
        coef, _ = _lstsq([ee.qdd, ee.qd] + hats, ee.tau)
        offs = coef[2:]
        out.append(
            {
                **base,
                "J": max(coef[0], 1e-6),
                "Dv": max(coef[1], 1e-7),
                "Dc": float(max(offs.mean(), 0.0)),
                **{f"dDc_{i}": float(o - offs.mean()) for i, o in enumerate(offs)},
            }
        )
    elif name in ("stribeck", "lugre"):
        for ws in (0.2, 0.5, 1.0, 2.0, 5.0):
            coef, _ = _lstsq(core + [np.exp(-((ee.qd / ws) ** 2)) * sg], ee.tau)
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


def starting_points(effect: Effect, base: Mapping[str, float], ee: EquationErrorData) -> list[dict]:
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
        grid = [
            {**b, "width": wd, "Dc": max(Dc - f * wd, 0.0)} for wd in (0.005, 0.01, 0.02, 0.04) for f in (0.0, 0.5, 1.0)
        ]
    elif name == "lugre":
        grid = [
            {**b, "sigma0": s0, "Fs": Dc * f, "vs": vs}
            for s0 in (5.0, 20.0, 100.0, 1000.0)
            for f in (1.0, 1.3)
            for vs in (0.3, 1.0)
        ]
    elif name == "load_dependent_friction":
        # the baseline absorbs Kl into J, Dc, Dv scaled by 1/(1 - Kl) (exact while the command drives the motion)
        grid = [
            {**b, "J": b["J"] * (1 - k), "Dc": Dc * (1 - k), "Dv": b["Dv"] * (1 - k), "Kl": k}
            for k in (0.05, 0.15, 0.3, 0.5)
        ] + [{**b, "Kl": 0.0}]
    elif name in ("cogging", "latency"):
        grid = []
    else:
        grid = [{**b, **effect.null(b)}]
    return _ee_starts(effect, ee, base) + grid


def presliding_evidence(res: Residuals, sigma: float, dt: float, Dc: float) -> tuple[float, float]:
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
