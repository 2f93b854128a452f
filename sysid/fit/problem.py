"""Output-error (free-run simulation) least squares of rotor models with CasADi + Ipopt.

The model's own ``step`` (written once in :mod:`tribology`) is evaluated
symbolically; the recording's command is replayed through it from the measured
initial state, and the simulated velocity is compared with the measured one.
Ipopt solves the bound-constrained problem with exact first derivatives and a
Gauss-Newton Hessian supplied through ``hess_lag``. Confidence intervals come
from the Gauss-Newton covariance, widened where the residual is not white
(Newey-West), so they stay honest on real data. The step functions of a long recording are
compiled to C when a compiler is present (:func:`jit_options`; the same numbers either way).
"""

from __future__ import annotations

import math
import time
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from scipy.signal import savgol_filter

from sysid.fit.metrics import fit_percent, nrmse, whiteness
from sysid.recording.base import Recording
from sysid.recording.sanity import MIN_SAMPLES
from tribology import CASADI, CoulombViscous, RotorModel
from tribology.errors import FitError, SolverError

Segment = tuple[Recording, int, int]  # recording, first sample, one past the last sample

MIN_FIT_SAMPLES = MIN_SAMPLES  # per recording and in all (the units sanity layer's minimum)
JIT_ENV = "BALLBOT_SYSID_JIT"  # set to 0 to keep CasADi's interpreter (no C compiler used)
# samples from which a problem's step functions are compiled: compiling costs ~0.1-0.2 s per function, which a
# short fit (a few thousand samples, ~10 iterations) does not win back
JIT_MIN_SAMPLES = 6000
_JIT: dict[str, Any] | None = None


def jit_options(n_samples: int) -> dict[str, Any]:
    """CasADi options that compile a step function to C for a problem of ``n_samples`` (7x faster sensitivity
    simulations and 2.4x faster simulations, measured on a 7875-sample LuGre fit) when it has at least
    :data:`JIT_MIN_SAMPLES` and a C compiler works here; ``{}`` (the interpreter, same numbers) otherwise or
    when :data:`JIT_ENV` is 0. The compiler is probed once per process."""
    global _JIT
    if n_samples < JIT_MIN_SAMPLES:
        return {}
    if _JIT is None:
        import atexit
        import os
        import shutil
        import tempfile

        import casadi as ca

        _JIT = {}
        if os.environ.get(JIT_ENV, "1") != "0":
            # sources and libraries in a private temporary folder, removed at exit (forked workers share it)
            folder = tempfile.mkdtemp(prefix="ballbot-sysid-jit-")
            atexit.register(shutil.rmtree, folder, True)
            opts = {
                "jit": True,
                "compiler": "shell",
                "jit_name": "ballbot_step",
                "jit_cleanup": False,  # the folder goes at exit, after which CasADi's own cleanup would warn
                "jit_options": {"flags": ["-O1"], "verbose": False, "directory": folder + os.sep, "cleanup": False},
            }
            try:
                x = ca.SX.sym("x")
                if float(ca.Function("probe", [x], [2 * x], opts)(1.5)) == 3.0:
                    _JIT = opts
            except Exception:  # no compiler, or one that fails: the interpreter gives the same numbers
                _JIT = {}
    return dict(_JIT)


def lag_range(model: RotorModel, segments: Sequence[Segment]) -> tuple[int, int]:
    """First and last lag j (command tau[k - j]; negative j = a later command) a step of ``model`` can see."""
    if model.max_delay == 0.0 and model.min_delay == 0.0:
        return 0, 0
    steps = np.concatenate([np.diff(r.t[a:b]) for r, a, b in segments if b - a > 1])
    h_min, h_max = float(np.min(steps)), float(np.max(steps))
    lo = int(math.floor(model.min_delay / (h_max if model.min_delay >= 0 else h_min))) - 1
    hi = int(math.ceil(model.max_delay / (h_min if model.max_delay >= 0 else h_max))) + 1
    return min(max(lo, 0) if model.min_delay >= 0 else lo, hi), hi


def _lag_windows(rec: Recording, idx: np.ndarray, j: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(tau[k - j], start, end) for the steps ``idx``: when command k - j was held, relative to t[k] [s].

    Samples before the first or after the last extend the recording with its first/last command
    at the median period.
    """
    n, dt = rec.n, rec.dt
    i = idx - j

    def stamp(m: np.ndarray) -> np.ndarray:
        inside = rec.t[np.clip(m, 0, n - 1)]
        return inside + np.where(m < 0, m, 0) * dt + np.where(m > n - 1, m - (n - 1), 0) * dt

    t_k = rec.t[idx]
    return rec.tau_cmd[np.clip(i, 0, n - 1)], stamp(i) - t_k, stamp(i + 1) - t_k


def _segment_arrays(segments: Sequence[Segment], lags: tuple[int, int] = (0, 0)) -> dict[str, np.ndarray]:
    """Concatenate segments into step inputs; sample k's prediction is compared with sample k+1.

    ``lags`` holds, for j in the lag range, rows tau_cmd[k - j], then the start and the end of the
    interval over which that command was held, relative to t[k] (earlier and later samples of the
    same recording where they exist, else its first/last command at the median period).
    """
    keys = ("h", "reset", "v0", "q", "t", "temp", "y", "w", "vmeas", "tau")
    cols: dict[str, list[np.ndarray]] = {k: [] for k in keys}
    lag_cols: list[np.ndarray] = []
    for rec, a, b in segments:
        n = b - a
        if n < 2:
            continue
        t = rec.t[a:b]
        h = np.empty(n)
        h[:-1] = np.diff(t)
        h[-1] = h[-2]
        reset = np.zeros(n)
        reset[0] = 1.0
        y_next = np.empty(n)
        y_next[:-1] = rec.qd[a + 1 : b]
        y_next[-1] = 0.0
        w = np.ones(n)
        w[-1] = 0.0  # the last step predicts past the segment
        w[np.abs(y_next) >= 0.995 * rec.limits["qd_range"]] = 0.0
        idx = np.arange(a, b)
        windows = [_lag_windows(rec, idx, j) for j in range(lags[0], lags[1] + 1)]
        lag_cols.append(np.vstack([x for win in windows for x in win]))
        cols["h"].append(h)
        cols["reset"].append(reset)
        cols["v0"].append(np.full(n, rec.qd[a]))
        q_mid = rec.q[a:b].copy()  # the measured angle at mid-step (position-dependent torques act along the step)
        q_mid[:-1] = 0.5 * (rec.q[a : b - 1] + rec.q[a + 1 : b])
        cols["q"].append(q_mid)
        cols["t"].append(t)
        cols["temp"].append(rec.temp_c[a:b] if rec.temp_c is not None else np.full(n, 25.0))
        cols["y"].append(y_next)
        cols["w"].append(w)
        cols["vmeas"].append(rec.qd[a:b])
        cols["tau"].append(rec.tau_cmd[a:b])
    if not lag_cols:
        raise FitError("no segment with at least two samples to fit")
    out = {k: np.concatenate(v) for k, v in cols.items()}
    out["lags"] = np.hstack(lag_cols)
    return out


def _callback_base():
    import casadi as ca

    return ca.Callback


class _GradF(_callback_base()):
    """Ipopt's grad_f: (x, p) -> (f, grad f), from the cached Gauss-Newton evaluation."""

    def __init__(self, owner: OutputErrorProblem, k: int):
        import casadi as ca

        ca.Callback.__init__(self)
        self.owner, self.k = owner, k
        self.construct("nlp_grad_f", {})

    def get_n_in(self):
        return 2

    def get_n_out(self):
        return 2

    def get_sparsity_in(self, i):
        import casadi as ca

        return ca.Sparsity.dense(self.k, 1) if i == 0 else ca.Sparsity.dense(0, 1)

    def get_sparsity_out(self, i):
        import casadi as ca

        return ca.Sparsity.dense(1, 1) if i == 0 else ca.Sparsity.dense(self.k, 1)

    def eval(self, arg):
        f, g, _ = self.owner._gauss_newton(np.asarray(arg[0]).ravel())
        return [f, g]


class _HessGN(_callback_base()):
    """Ipopt's hess_lag: (x, p, lam_f, lam_g) -> triu(lam_f * J'WJ / sum w)."""

    def __init__(self, owner: OutputErrorProblem, k: int):
        import casadi as ca

        ca.Callback.__init__(self)
        self.owner, self.k = owner, k
        self.construct("nlp_hess_l", {})

    def get_n_in(self):
        return 4

    def get_n_out(self):
        return 1

    def get_sparsity_in(self, i):
        import casadi as ca

        return [
            ca.Sparsity.dense(self.k, 1),
            ca.Sparsity.dense(0, 1),
            ca.Sparsity.dense(1, 1),
            ca.Sparsity.dense(0, 1),
        ][i]

    def get_sparsity_out(self, i):
        import casadi as ca

        return ca.Sparsity.upper(self.k)

    def eval(self, arg):
        import casadi as ca

        _, _, H = self.owner._gauss_newton(np.asarray(arg[0]).ravel())
        return [ca.triu(ca.DM(float(arg[2]) * H))]


class OutputErrorProblem:
    """Free-run velocity residuals of ``model`` over ``segments`` as a CasADi function of the free parameters.

    The velocity (and any internal friction state) is simulated; the measured
    wheel angle is used as an input for position-dependent terms (it is measured
    to 16 bits, far better than a simulated angle would track it).
    """

    def __init__(self, model: RotorModel, segments: Sequence[Segment], free: Sequence[str], fixed: Mapping[str, float]):
        import casadi as ca

        self.model = model
        self.free = list(free)
        self.fixed = {k: float(v) for k, v in fixed.items() if k not in self.free}
        missing = [n for n in model.parameter_names() if n not in self.free and n not in self.fixed]
        if missing:
            raise FitError(f"parameters {', '.join(missing)} are neither fitted nor fixed")
        self.scale = np.array([model.parameter(n).scale for n in self.free])
        self.lags = lag_range(model, segments)
        self.data = _segment_arrays(segments, self.lags)
        n_rows = 3 * (self.lags[1] - self.lags[0] + 1)
        self.n = int(self.data["y"].size)

        k = len(self.free)
        ns = 1 + model.n_extra_states
        theta = ca.SX.sym("theta", k)
        p = dict(self.fixed)
        for i, name in enumerate(self.free):
            p[name] = theta[i] * float(self.scale[i])
        x = ca.SX.sym("x", ns)  # velocity [rad/s], internal states
        lags = ca.SX.sym("lags", n_rows)
        u = ca.SX.sym("u", 6)  # h, reset, v0, q, t, temp
        h, reset, v0, q, t, temp = (u[i] for i in range(6))
        xi = ca.SX.sym("xi", ns)  # state entering the step (after a possible reset)
        if self.lags == (0, 0):
            tau_cmd = lags[0]  # no delay: the step's own command
        else:
            tau_cmd = model.delayed_command(
                p, [(lags[i], lags[i + 1], lags[i + 2]) for i in range(0, n_rows, 3)], h, CASADI
            )
        tau_app = model.applied_torque(p, tau_cmd, CASADI)
        v_out, extra = model.step_state(p, xi[0], tuple(xi[i] for i in range(1, ns)), q, tau_app, h, t, temp, CASADI)
        x_out_i = ca.vertcat(v_out, *extra)
        x0 = ca.vertcat(v0, *model.reset_extra(p, v0, tau_app, CASADI))
        x_in = reset * x0 + (1 - reset) * x
        uu = ca.vertcat(lags, u)
        self._sym = (x, xi, x_out_i, x_in, reset, uu, theta, ns, k)
        step = ca.Function("step", [x, uu, theta], [ca.substitute(x_out_i, xi, x_in)], jit_options(self.n))
        self._step = step
        th = ca.MX.sym("theta", k)
        self._U = ca.DM(
            np.vstack([self.data["lags"]] + [self.data[key] for key in ("h", "reset", "v0", "q", "t", "temp")])
        )
        v_sim = step.mapaccum("sim", self.n)(ca.DM.zeros(ns), self._U, ca.repmat(th, 1, self.n))[0, :].T
        self.sim_fn = ca.Function("v_sim", [th], [v_sim])
        self.wsum = float(np.sum(self.data["w"]))
        if self.wsum < k + 1:
            raise FitError("too few usable samples to fit (all saturated or too short)")
        self._nlp_built = False

    def _build_nlp(self) -> None:
        """Sensitivity simulation, gradient, Gauss-Newton Hessian and the NLP (built on first use)."""
        import casadi as ca

        if self._nlp_built:
            return
        x, xi, x_out_i, x_in, reset, uu, theta, ns, k = self._sym
        # Forward sensitivities dx/dtheta carried along the simulation (exact, by AD of one step).
        S = ca.SX.sym("S", ns, k)
        S_out_i = ca.jacobian(x_out_i, xi) @ ((1 - reset) * S) + ca.jacobian(x_out_i, theta)
        x_out = ca.substitute(x_out_i, xi, x_in)
        S_out = ca.substitute(S_out_i, xi, x_in)
        step_sens = ca.Function(
            "step_sens", [ca.vertcat(x, ca.vec(S)), uu, theta], [ca.vertcat(x_out, ca.vec(S_out))], jit_options(self.n)
        )
        th = ca.MX.sym("theta", k)
        XS = step_sens.mapaccum("sim_sens", self.n)(ca.DM.zeros(ns + ns * k), self._U, ca.repmat(th, 1, self.n))
        jac = XS[ns::ns, :].T  # d v_sim / d theta, n x k
        y = ca.DM(self.data["y"])
        r_s = XS[0, :].T - y
        self.res_jac = ca.Function("res_jac", [th], [r_s, jac])
        w = ca.DM(self.data["w"])
        r = self.sim_fn(th) - y
        # Ipopt asks for the gradient and the Hessian at the same points: one sensitivity
        # simulation serves both (cached callbacks around res_jac).
        self._cache: tuple[bytes, float, np.ndarray, np.ndarray] | None = None
        self.grad_f = _GradF(self, k)
        self.hess_lag = _HessGN(self, k)
        self.nlp = {"x": th, "f": 0.5 * ca.dot(w * r, r) / self.wsum}
        self._nlp_built = True

    def _gauss_newton(self, theta_s: np.ndarray) -> tuple[float, np.ndarray, np.ndarray]:
        """(f, gradient, Gauss-Newton Hessian) of the scaled objective, cached per point."""
        key = np.asarray(theta_s, float).tobytes()
        if self._cache is None or self._cache[0] != key:
            r, J = self.res_jac(theta_s)
            r, J = np.asarray(r).ravel(), np.asarray(J)
            w = self.data["w"]
            wr = w * r
            self._cache = (key, 0.5 * float(wr @ r) / self.wsum, J.T @ wr / self.wsum, (J.T * w) @ J / self.wsum)
        return self._cache[1], self._cache[2], self._cache[3]

    def one_step(self, values: Mapping[str, float]) -> np.ndarray:
        """One-step-ahead velocity prediction from each measured sample (internal states start at 0)."""
        import casadi as ca

        ns = 1 + self.model.n_extra_states
        X = np.zeros((ns, self.n))
        X[0] = self.data["vmeas"]
        U = np.array(self._U)
        U_reset = U.copy()
        U_reset[-5] = 0.0  # no reset: feed the measured state directly
        th = ca.repmat(ca.DM(self.to_scaled(values)), 1, self.n)
        return np.asarray(self._step.map(self.n)(ca.DM(X), ca.DM(U_reset), th))[0]

    def to_scaled(self, values: Mapping[str, float]) -> np.ndarray:
        return np.array([values[n] for n in self.free]) / self.scale

    def to_values(self, theta_s: np.ndarray) -> dict[str, float]:
        out = dict(self.fixed)
        out.update({n: float(v * s) for n, v, s in zip(self.free, theta_s, self.scale)})
        return out

    def solve(
        self, initial: Mapping[str, float], max_iter: int = 100, tol: float = 1e-10
    ) -> tuple[dict[str, float], dict]:
        import casadi as ca

        self._build_nlp()
        lbx = [self.model.parameter(n).lower / s for n, s in zip(self.free, self.scale)]
        ubx = [self.model.parameter(n).upper / s for n, s in zip(self.free, self.scale)]
        x0 = np.clip(self.to_scaled(initial), lbx, ubx)
        opts = {
            "hess_lag": self.hess_lag,
            "grad_f": self.grad_f,
            "print_time": False,
            "ipopt": {
                "print_level": 0,
                "sb": "yes",
                "max_iter": max_iter,
                "tol": tol,
                "acceptable_tol": 1e3 * tol,
                "acceptable_iter": 5,
                "mu_strategy": "adaptive",
            },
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
        self._build_nlp()
        r, J = self.res_jac(self.to_scaled(values))
        return np.asarray(r).ravel(), np.asarray(J)

    def simulate(self, values: Mapping[str, float]) -> np.ndarray:
        return np.asarray(self.sim_fn(self.to_scaled(values))).ravel()

    def gauss_newton_step(self, values: Mapping[str, float]) -> np.ndarray:
        """The Gauss-Newton step from ``values`` in physical units (zero at a least-squares optimum)."""
        r, J = self.residuals(values)
        keep = self.data["w"] > 0
        step, *_ = np.linalg.lstsq(J[keep], -r[keep], rcond=None)
        return step * self.scale

    def covariance(self, values: Mapping[str, float]) -> tuple[np.ndarray, float]:
        """Covariance of the free parameters (physical units) and the residual std.

        The larger (per parameter) of the Gauss-Newton covariance s^2 (J'WJ)^-1 and
        the Newey-West sandwich estimate, so coloured residuals widen the intervals.
        """
        r, J = self.residuals(values)
        keep = self.data["w"] > 0
        cov, s = robust_covariance(r[keep], J[keep])
        D = np.diag(self.scale)
        return D @ cov @ D, s


def robust_covariance(r: np.ndarray, J: np.ndarray) -> tuple[np.ndarray, float]:
    """Covariance of least-squares parameters from residuals ``r`` (n,) and their Jacobian ``J`` (n, k).

    The larger (per parameter) of the Gauss-Newton covariance s^2 (J'J)^-1 and the Newey-West
    sandwich estimate, with the Gauss-Newton correlations: coloured residuals widen the intervals.
    Returns (covariance in the units of J's columns, residual std s); FitError when J'J is singular.
    """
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
    return corr * np.outer(std, std), math.sqrt(s2)


def equation_error_coefficients(recordings: Sequence[Recording]) -> tuple[float, float, float] | None:
    """Linear least squares u = a*qdd + b*qd + c*sign(qd) on moving samples (u: the command column).

    Velocity and acceleration are Savitzky-Golay estimates; samples near saturation and non-finite
    or overflowing rows (LAPACK spins on them; the sanity layer names such samples first) are left out.
    None when fewer than 11 samples move or the solution is not finite.
    """
    rows, rhs = [], []
    for rec in recordings:
        if rec.n < 31:
            continue
        qd_s = savgol_filter(rec.qd, 31, 3)
        qdd = savgol_filter(rec.qd, 31, 3, deriv=1, delta=rec.dt)
        moving = np.abs(qd_s) > max(8.0 * noise_level(rec.qd), 0.2)
        moving &= np.abs(rec.qd) < 0.95 * rec.limits["qd_range"]
        rows.append(np.column_stack([qdd[moving], qd_s[moving], np.sign(qd_s[moving])]))
        rhs.append(rec.tau_cmd[moving])
    if not rows:
        return None
    A, b = np.vstack(rows), np.concatenate(rhs)
    ok = np.all(np.isfinite(A), axis=1) & np.isfinite(b) & np.all(np.abs(A) < 1e150, axis=1)
    if np.count_nonzero(ok) <= 10:
        return None
    sol, *_ = np.linalg.lstsq(A[ok], b[ok], rcond=None)
    return (float(sol[0]), float(sol[1]), float(sol[2])) if np.all(np.isfinite(sol)) else None


def equation_error_guess(recordings: Sequence[Recording], model: RotorModel) -> dict[str, float]:
    """Initial J, Dv, Dc from linear least squares tau = J*qdd + Dv*qd + Dc*sign(qd) on moving samples."""
    guess = model.nominal()
    sol = equation_error_coefficients(recordings)
    if sol is not None:
        for name, value in zip(("J", "Dv", "Dc"), sol):
            prm = model.parameter(name)
            guess[name] = float(np.clip(value, prm.lower * 10 if prm.lower > 0 else 0.0, prm.upper))
        if guess["J"] <= model.parameter("J").lower * 10:
            guess["J"] = model.parameter("J").nominal
    return guess


def noise_level(qd: np.ndarray) -> float:
    """Robust white-noise std of a velocity signal [rad/s], model-free.

    Median absolute third difference: for white noise var(d3) = 20*sigma^2, while a
    smooth motion (ramps, a chirp of a few Hz at 500 Hz) barely contributes and
    isolated kinks (breakaway, stops) are ignored by the median.
    """
    d = np.diff(np.asarray(qd, float), n=3)
    if d.size == 0:
        return 1e-6
    mad = float(np.median(np.abs(d - np.median(d))))
    return max(1.4826 * mad / math.sqrt(20.0), 1e-6)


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


CONVERGED = ("Solve_Succeeded", "Solved_To_Acceptable_Level")


def _finite(values: Mapping[str, float]) -> bool:
    return all(math.isfinite(float(v)) for v in values.values())


def _require_converged(
    info: dict[str, Any], values: Mapping[str, float], what: str, problem: OutputErrorProblem
) -> None:
    """Raise SolverError (exit 3) unless Ipopt converged to finite values, or stopped at a settled optimum.

    The friction model is not smooth at stick, so Ipopt can stop at its iteration limit although it has
    reached the optimum: that is accepted when the Gauss-Newton step from the final point is below half
    of every parameter's standard deviation; ``info`` then has ``settled`` True and ``success`` True,
    and ``status`` says what Ipopt reported.
    """
    finite = _finite(values)
    if info.get("status") in CONVERGED and finite:
        return
    if finite:
        try:
            cov, _ = problem.covariance(values)
            std = np.sqrt(np.maximum(np.diag(cov), 0.0))
            step = problem.gauss_newton_step(values)
        except (FitError, np.linalg.LinAlgError):
            std = step = np.full(1, np.nan)
        if np.all(np.isfinite(step)) and np.all(np.isfinite(std)) and np.all(np.abs(step) <= 0.5 * std):
            info.update(status=f"settled ({info.get('status')}; Gauss-Newton step below 0.5 sigma)", success=True)
            info["settled"] = True
            return
    raise SolverError(
        f"{what} did not converge (Ipopt: {info.get('status', '?')} after {info.get('iterations', '?')} iterations"
        f"{'' if finite else ', non-finite parameters'}); try: check the units and corrupt samples of the "
        "recording, a longer recording with both directions of motion, or --holdout 0"
    )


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
    _require_converged(info, values, "the fit", full)
    cov, sigma = full.covariance(values)
    if not np.all(np.isfinite(cov)) or not math.isfinite(sigma):
        raise SolverError(
            "the fit's covariance is not finite (NaN intervals); check the recording for corrupt samples "
            "and that the excitation moves the motor in both directions"
        )
    v_sim = full.simulate(values)
    y, w = full.data["y"], full.data["w"] > 0
    resid = (v_sim - y)[w]
    elapsed_full = time.perf_counter() - t0

    params = {}
    for i, name in enumerate(free):
        prm = model.parameter(name)
        std = float(math.sqrt(max(cov[i, i], 0.0)))
        params[name] = ParamEstimate(
            name, values[name], std, (values[name] - 1.96 * std, values[name] + 1.96 * std), prm.units
        )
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
            train_problem = OutputErrorProblem(model, train, free, fixed)
            train_values, train_info = train_problem.solve(values)
            _require_converged(train_info, train_values, "the held-out refit", train_problem)
            test_problem = OutputErrorProblem(model, test, free, fixed)
            v_test = test_problem.simulate(train_values)
            tw = test_problem.data["w"] > 0
            e = nrmse(test_problem.data["y"][tw], v_test[tw])
            heldout.update(
                {
                    "nrmse": e,
                    "fit_percent": fit_percent(e),
                    "rmse": float(np.sqrt(np.mean((v_test - test_problem.data["y"])[tw] ** 2))),
                    "n_samples": int(np.count_nonzero(tw)),
                    "train_params": train_values,
                }
            )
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
        traces.append(
            {
                "recording": r,
                "t": r.t[1:],
                "qd": r.qd[1:],
                "qd_sim": v_sim[offset : offset + n - 1],
                "tau_cmd": r.tau_cmd[1:],
            }
        )
        offset += n
    return FitResult(model.name, params, metrics, info, heldout, whiteness(resid), traces)
