"""Output-error (free-run simulation) least squares of rotor models with CasADi + Ipopt.

The model's own ``step`` (written once in :mod:`tribology`) is evaluated
symbolically; the recording's command is replayed through it from the measured
initial state, and the simulated velocity is compared with the measured one.
Ipopt solves the bound-constrained problem with exact first derivatives and a
Gauss-Newton Hessian supplied through ``hess_lag``. Confidence intervals come
from the Gauss-Newton covariance, widened where the residual is not white
(Newey-West), so they stay honest on real data.
"""

from __future__ import annotations

import math
import time
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field

import numpy as np
from scipy.signal import savgol_filter

from tribology import CASADI, CoulombViscous, RotorModel

from .errors import FitError
from .metrics import fit_percent, nrmse, whiteness
from .recording import Recording

Segment = tuple[Recording, int, int]  # recording, first sample, one past the last sample

MIN_FIT_SAMPLES = 200


def _segment_arrays(segments: Sequence[Segment]) -> dict[str, np.ndarray]:
    """Concatenate segments into step inputs; sample k's prediction is compared with sample k+1."""
    cols: dict[str, list[np.ndarray]] = {k: [] for k in ("tau", "h", "reset", "v0", "q0", "t", "temp", "y", "w")}
    for rec, a, b in segments:
        n = b - a
        if n < 2:
            continue
        t = rec.t[a:b]
        h = np.empty(n)
        h[:-1] = np.diff(t)
        h[-1] = h[-2] if n > 1 else rec.dt
        reset = np.zeros(n)
        reset[0] = 1.0
        y_next = np.empty(n)
        y_next[:-1] = rec.qd[a + 1:b]
        y_next[-1] = 0.0
        w = np.ones(n)
        w[-1] = 0.0  # the last step predicts past the segment
        sat = np.abs(y_next) >= 0.995 * rec.limits["qd_range"]
        w[sat] = 0.0
        temp = rec.temp_c[a:b] if rec.temp_c is not None else np.full(n, 25.0)
        cols["tau"].append(rec.tau_cmd[a:b])
        cols["h"].append(h)
        cols["reset"].append(reset)
        cols["v0"].append(np.full(n, rec.qd[a]))
        cols["q0"].append(np.full(n, rec.q[a]))
        cols["t"].append(t)
        cols["temp"].append(temp)
        cols["y"].append(y_next)
        cols["w"].append(w)
    if not cols["tau"]:
        raise FitError("no segment with at least two samples to fit")
    return {k: np.concatenate(v) for k, v in cols.items()}


class OutputErrorProblem:
    """Free-run velocity residuals of ``model`` over ``segments`` as a CasADi function of the free parameters."""

    def __init__(self, model: RotorModel, segments: Sequence[Segment], free: Sequence[str], fixed: Mapping[str, float]):
        import casadi as ca

        self.model = model
        self.free = list(free)
        self.fixed = {k: float(v) for k, v in fixed.items() if k not in self.free}
        missing = [n for n in model.parameter_names() if n not in self.free and n not in self.fixed]
        if missing:
            raise FitError(f"parameters {', '.join(missing)} are neither fitted nor fixed")
        self.scale = np.array([model.parameter(n).scale for n in self.free])
        self.data = _segment_arrays(segments)
        self.n = int(self.data["y"].size)

        k = len(self.free)
        theta = ca.SX.sym("theta", k)
        p = dict(self.fixed)
        for i, name in enumerate(self.free):
            p[name] = theta[i] * float(self.scale[i])
        x = ca.SX.sym("x", 2)  # velocity [rad/s], angle [rad]
        u = ca.SX.sym("u", 7)  # tau, h, reset, v0, q0, t, temp
        tau, h, reset, v0, q0, t, temp = (u[i] for i in range(7))
        xi = ca.SX.sym("xi", 2)  # state entering the step (after a possible reset)
        tau_app = model.applied_torque(p, tau, CASADI)
        v_out = model.step(p, xi[0], xi[1], tau_app, h, t, temp, CASADI)
        x_out_i = ca.vertcat(v_out, xi[1] + 0.5 * h * (xi[0] + v_out))
        # Forward sensitivities dx/dtheta carried along the simulation (exact, by AD of one step).
        S = ca.SX.sym("S", 2, k)
        S_out_i = ca.jacobian(x_out_i, xi) @ ((1 - reset) * S) + ca.jacobian(x_out_i, theta)
        x_in = ca.vertcat(reset * v0 + (1 - reset) * x[0], reset * q0 + (1 - reset) * x[1])
        x_out = ca.substitute(x_out_i, xi, x_in)
        S_out = ca.substitute(S_out_i, xi, x_in)
        step = ca.Function("step", [x, u, theta], [x_out])
        step_sens = ca.Function("step_sens", [ca.vertcat(x, ca.vec(S)), u, theta],
                                [ca.vertcat(x_out, ca.vec(S_out))])

        th = ca.MX.sym("theta", k)
        U = ca.DM(np.vstack([self.data[key] for key in ("tau", "h", "reset", "v0", "q0", "t", "temp")]))
        TH = ca.repmat(th, 1, self.n)
        v_sim = step.mapaccum("sim", self.n)(ca.DM.zeros(2), U, TH)[0, :].T
        XS = step_sens.mapaccum("sim_sens", self.n)(ca.DM.zeros(2 + 2 * k), U, TH)
        jac = XS[2::2, :].T  # d v_sim / d theta, n x k
        y = ca.DM(self.data["y"])
        self.sim_fn = ca.Function("v_sim", [th], [v_sim])
        self.res_jac = ca.Function("res_jac", [th], [XS[0, :].T - y, jac])
        self.wsum = float(np.sum(self.data["w"]))
        if self.wsum < k + 1:
            raise FitError("too few usable samples to fit (all saturated or too short)")
        w = ca.DM(self.data["w"])
        r = v_sim - y
        f = 0.5 * ca.dot(w * r, r) / self.wsum
        lam_f = ca.MX.sym("lam_f")
        H = lam_f * (jac.T @ (jac * ca.repmat(w, 1, k))) / self.wsum
        self.grad_f = ca.Function(
            "nlp_grad_f", [th, ca.MX.sym("p", 0)],
            [0.5 * ca.dot(w * (XS[0, :].T - y), XS[0, :].T - y) / self.wsum,
             jac.T @ (w * (XS[0, :].T - y)) / self.wsum],
        )
        self.hess_lag = ca.Function(
            "nlp_hess_l", [th, ca.MX.sym("p", 0), lam_f, ca.MX.sym("lam_g", 0)], [ca.triu(H)]
        )
        self.nlp = {"x": th, "f": f}

    def to_scaled(self, values: Mapping[str, float]) -> np.ndarray:
        return np.array([values[n] for n in self.free]) / self.scale

    def to_values(self, theta_s: np.ndarray) -> dict[str, float]:
        out = dict(self.fixed)
        out.update({n: float(v * s) for n, v, s in zip(self.free, theta_s, self.scale)})
        return out

    def solve(self, initial: Mapping[str, float], max_iter: int = 100) -> tuple[dict[str, float], dict]:
        import casadi as ca

        lbx = [self.model.parameter(n).lower / s for n, s in zip(self.free, self.scale)]
        ubx = [self.model.parameter(n).upper / s for n, s in zip(self.free, self.scale)]
        x0 = np.clip(self.to_scaled(initial), lbx, ubx)
        opts = {
            "hess_lag": self.hess_lag,
            "grad_f": self.grad_f,
            "print_time": False,
            "ipopt": {"print_level": 0, "sb": "yes", "max_iter": max_iter, "tol": 1e-10,
                      "acceptable_tol": 1e-7, "mu_strategy": "adaptive"},
        }
        solver = ca.nlpsol("fit", "ipopt", self.nlp, opts)
        t0 = time.perf_counter()
        sol = solver(x0=x0, lbx=lbx, ubx=ubx)
        stats = solver.stats()
        info = {
            "solver": "ipopt",
            "hessian": "gauss-newton",
            "status": stats.get("return_status", "?"),
            "success": bool(stats.get("success", False)),
            "iterations": int(stats.get("iter_count", -1)),
            "time_s": time.perf_counter() - t0,
        }
        return self.to_values(np.asarray(sol["x"]).ravel()), info

    def residuals(self, values: Mapping[str, float]) -> tuple[np.ndarray, np.ndarray]:
        r, J = self.res_jac(self.to_scaled(values))
        return np.asarray(r).ravel(), np.asarray(J)

    def simulate(self, values: Mapping[str, float]) -> np.ndarray:
        return np.asarray(self.sim_fn(self.to_scaled(values))).ravel()

    def covariance(self, values: Mapping[str, float]) -> tuple[np.ndarray, float]:
        """Covariance of the free parameters (physical units) and the residual std.

        The larger (per parameter) of the Gauss-Newton covariance s^2 (J'WJ)^-1 and
        the Newey-West sandwich estimate, so coloured residuals widen the intervals.
        """
        r, J = self.residuals(values)
        w = self.data["w"]
        keep = w > 0
        r, J = r[keep], J[keep]
        n, k = J.shape
        s2 = float(r @ r) / max(n - k, 1)
        JtJ = J.T @ J
        try:
            JtJ_inv = np.linalg.inv(JtJ)
        except np.linalg.LinAlgError:
            raise FitError("parameters are not identifiable from this data (singular Gauss-Newton matrix)") from None
        cov_gn = s2 * JtJ_inv
        g = J * r[:, None]
        lag = int(math.ceil(4.0 * (n / 100.0) ** (2.0 / 9.0)))
        S = g.T @ g
        for l in range(1, lag + 1):
            G = g[l:].T @ g[:-l]
            S += (1.0 - l / (lag + 1.0)) * (G + G.T)
        cov_hac = JtJ_inv @ S @ JtJ_inv * n / max(n - k, 1)
        std = np.sqrt(np.maximum(np.diag(cov_gn), np.diag(cov_hac)))
        corr = cov_gn / np.sqrt(np.outer(np.diag(cov_gn), np.diag(cov_gn)))
        cov = corr * np.outer(std, std)
        D = np.diag(self.scale)
        return D @ cov @ D, math.sqrt(s2)


def equation_error_guess(recordings: Sequence[Recording], model: RotorModel) -> dict[str, float]:
    """Initial J, Dv, Dc from linear least squares tau = J*qdd + Dv*qd + Dc*sign(qd) on moving samples."""
    rows, rhs = [], []
    for rec in recordings:
        if rec.n < 31:
            continue
        qd_s = savgol_filter(rec.qd, 31, 3)
        qdd = savgol_filter(rec.qd, 31, 3, deriv=1, delta=rec.dt)
        sigma = noise_level(rec.qd)
        moving = np.abs(qd_s) > max(8.0 * sigma, 0.2)
        moving &= np.abs(rec.qd) < 0.95 * rec.limits["qd_range"]
        rows.append(np.column_stack([qdd[moving], qd_s[moving], np.sign(qd_s[moving])]))
        rhs.append(rec.tau_cmd[moving])
    guess = model.nominal()
    if rows and sum(len(r) for r in rhs) > 10:
        A, b = np.vstack(rows), np.concatenate(rhs)
        sol, *_ = np.linalg.lstsq(A, b, rcond=None)
        for name, value in zip(("J", "Dv", "Dc"), sol):
            prm = model.parameter(name)
            if np.isfinite(value):
                guess[name] = float(np.clip(value, prm.lower * 10 if prm.lower > 0 else 0.0, prm.upper))
        if guess["J"] <= model.parameter("J").lower * 10:
            guess["J"] = model.parameter("J").nominal
    return guess


def noise_level(qd: np.ndarray) -> float:
    """Robust white-noise std of a velocity signal from its first differences [rad/s]."""
    d = np.diff(np.asarray(qd, float))
    mad = float(np.median(np.abs(d - np.median(d))))
    return max(1.4826 * mad / math.sqrt(2.0), 1e-6)


@dataclass
class ParamEstimate:
    name: str
    value: float
    std: float
    ci95: tuple[float, float]
    units: str

    def to_json(self) -> dict:
        return {"value": self.value, "std": self.std, "ci95": list(self.ci95), "units": self.units}


@dataclass
class FitResult:
    """Everything ``ballbot fit`` reports for one motor."""

    model: str
    params: dict[str, ParamEstimate]
    metrics: dict
    solver: dict
    heldout: dict
    whiteness: dict
    traces: list[dict] = field(default_factory=list)  # per recording: t, qd, qd_sim, tau_cmd

    def values(self) -> dict[str, float]:
        return {k: p.value for k, p in self.params.items()}


def fit_recordings(
    recordings: Sequence[Recording],
    model: RotorModel | None = None,
    holdout_fraction: float = 0.3,
    initial: Mapping[str, float] | None = None,
    free: Sequence[str] | None = None,
    fixed: Mapping[str, float] | None = None,
) -> FitResult:
    """Fit ``model`` (default Coulomb + viscous + inertia) to one motor's recordings.

    The reported parameters and intervals use all samples; the held-out check
    refits on the first ``1 - holdout_fraction`` of every recording and scores the
    free-run prediction on the rest.
    """
    model = model or CoulombViscous()
    recordings = list(recordings)
    if not recordings:
        raise FitError("no recordings to fit")
    total = sum(r.n for r in recordings)
    if total < MIN_FIT_SAMPLES:
        raise FitError(f"only {total} samples in all; a fit needs at least {MIN_FIT_SAMPLES}")
    free = list(free or model.parameter_names())
    fixed = dict(fixed or {})
    start = dict(initial) if initial else equation_error_guess(recordings, model)
    start.update(fixed)
    for name in model.parameter_names():
        start.setdefault(name, model.parameter(name).nominal)

    t0 = time.perf_counter()
    full = OutputErrorProblem(model, [(r, 0, r.n) for r in recordings], free, fixed)
    values, info = full.solve(start)
    cov, sigma = full.covariance(values)
    v_sim = full.simulate(values)
    y, w = full.data["y"], full.data["w"] > 0
    resid = (v_sim - y)[w]
    elapsed_full = time.perf_counter() - t0

    params = {}
    for i, name in enumerate(free):
        prm = model.parameter(name)
        std = float(math.sqrt(max(cov[i, i], 0.0)))
        params[name] = ParamEstimate(name, values[name], std, (values[name] - 1.96 * std, values[name] + 1.96 * std), prm.units)
    for name, value in fixed.items():
        params[name] = ParamEstimate(name, float(value), 0.0, (float(value), float(value)), model.parameter(name).units)

    heldout = {"fraction": holdout_fraction}
    if 0.0 < holdout_fraction < 1.0:
        train, test = [], []
        for r in recordings:
            s = int(round(r.n * (1.0 - holdout_fraction)))
            if s >= 2 and r.n - s >= 2:
                train.append((r, 0, s))
                test.append((r, s, r.n))
        if train and test:
            train_values, _ = OutputErrorProblem(model, train, free, fixed).solve(values)
            test_problem = OutputErrorProblem(model, test, free, fixed)
            v_test = test_problem.simulate(train_values)
            tw = test_problem.data["w"] > 0
            e = nrmse(test_problem.data["y"][tw], v_test[tw])
            heldout.update({
                "nrmse": e,
                "fit_percent": fit_percent(e),
                "rmse": float(np.sqrt(np.mean((v_test - test_problem.data["y"])[tw] ** 2))),
                "n_samples": int(np.count_nonzero(tw)),
                "train_params": train_values,
            })
    metrics = {
        "n_samples": int(np.count_nonzero(w)),
        "n_recordings": len(recordings),
        "rmse": float(np.sqrt(np.mean(resid**2))),
        "sigma": sigma,
        "nrmse": nrmse(y[w], v_sim[w]),
        "fit_percent": fit_percent(nrmse(y[w], v_sim[w])),
        "fit_time_s": elapsed_full,
    }
    traces, offset = [], 0
    for r in recordings:
        n = r.n
        traces.append({
            "recording": r, "t": r.t[1:], "qd": r.qd[1:], "qd_sim": v_sim[offset:offset + n - 1],
            "tau_cmd": r.tau_cmd[1:],
        })
        offset += n
    return FitResult(model.name, params, metrics, info, heldout, whiteness(resid), traces)
