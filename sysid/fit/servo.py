"""Closed-loop output-error fit of position-controlled servo recordings (``input: servo``), pendulum or wheel.

The simulated angle (:mod:`sysid.fit.servo_sim`: the firmware loop on the simulated state, the DC
motor kt [N m/A], R [ohm], the rotor inertia J [kg m^2] plus the rig's known inertia and gravity,
the friction model, torque-off phases as free motion) is compared with the measured angle at every
sample; scipy's trust-region least squares fits the parameters shared by all the recordings, with a
finite-difference Jacobian computed in one batched simulation. The gravity torque of the known rig
anchors the torque scale, so kt/R, J, Dc and Dv are each identifiable; torque-off phases (no
back-EMF) separate kt^2/R from Dv, and hence kt from R. Values from the metadata
(``torque_constant``, ``resistance``, ``inertia``) are held fixed.

Validation as the servo literature reports it (Rhoban's BAM): the mean absolute error of the
simulated angle, in mrad, next to the NRMSE. The hold-out is either the last ``fraction`` of every
recording (time split) or every recording at one condition (``by="kp"``: one firmware gain;
``by="trajectory"``: one goal trajectory), refitted on the others and scored on those.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass

import numpy as np
from scipy.optimize import least_squares
from scipy.signal import savgol_filter

from sysid.fit.electrical import ElectricalSetup, electrical_summary
from sysid.fit.metrics import fit_percent, nrmse, whiteness
from sysid.fit.problem import FitResult, ParamEstimate
from sysid.fit.servo_covariance import servo_covariance
from sysid.fit.servo_sim import ServoRun, servo_run, simulate_batch
from sysid.recording.base import Recording
from sysid.recording.voltage import input_kind, known_values
from tribology import (
    ComposedModel,
    CoulombViscous,
    DCMotor,
    Parameter,
    PositionDependentFriction,
    RotorModel,
    effect_by_name,
)
from tribology.errors import FitError, SolverError
from tribology.servo import servo_family

HOLDOUT_BY = ("kp", "trajectory")
EQUATION = (
    "V = clip(kp_s*(goal - q) - kd_s*qd, +-max_duty)*supply (torque on; 0 off); "
    "(J + J_rig)*qdd = kt/R*V - (Dv + [current flows]*kt^2/R)*qd - Dc*Sign(qd) - m_eff*g*l*sin(q)"
)
# friction laws and the command path's effects (coulomb_asymmetry's Dc_pos, Dc_neg replace Dc)
SERVO_EFFECTS = (
    "stribeck",
    "load_dependent_friction",
    "backdrive_asymmetry",
    "latency",
    "deadzone",
    "coulomb_asymmetry",
    "lugre",
    "cogging",
    "friction_drift",
    "position_dependent_friction",
)
FD_STEP = 3e-3  # forward-difference step, relative to each scaled parameter (at least 0.1 of its scale)
DELAY_STARTS = (0.002, 0.006, 0.015, 0.03)  # s, the grid a latency fit also starts from (lowest cost first)
COGGING_HARMONICS = range(1, 65)  # cycles per output revolution the cogging start searches (two cycles covered)
KNOT_MIN_SAMPLES = 50  # moving samples within a friction knot's reach (one knot spacing) for it to be fitted


def is_servo(recordings: Sequence[Recording]) -> bool:
    """True when every recording is a servo log; FitError (one line) when servo and other logs are mixed."""
    kinds = [input_kind(r.meta, r.label) == "servo" for r in recordings]
    if any(kinds) and not all(kinds):
        raise FitError("recordings mix servo logs (input: servo) and other commands; fit them separately")
    return bool(kinds) and all(kinds)


def servo_models(effects: Sequence[str] = ()) -> tuple[RotorModel, ComposedModel]:
    """(friction model the simulation steps, the reported model coulomb_viscous+dc_motor+effects)."""
    for name in effects:
        if name not in SERVO_EFFECTS:
            raise FitError(f"effect {name!r} is not available in a servo fit; choose from {', '.join(SERVO_EFFECTS)}")
    for a in effects:
        clash = [b for b in effects if b in effect_by_name(a).conflicts]
        if clash:
            raise FitError(f"effect {a!r} has its own friction law and cannot be combined with {', '.join(clash)}")
    try:
        friction = ComposedModel([effect_by_name(n) for n in effects])
        reported = ComposedModel([DCMotor(), *(effect_by_name(n) for n in effects)])
    except ValueError as exc:
        raise FitError(str(exc)) from None
    return friction, reported


@dataclass
class _Problem:
    """Least squares over the scaled free parameters x = value/scale; residual = q_sim - q at the chosen samples."""

    friction: RotorModel
    runs: list[ServoRun]
    masks: list[np.ndarray]  # per run, samples in the residual
    free: list[str]
    fixed: dict[str, float]
    scale: np.ndarray
    substeps: int

    def values(self, x: np.ndarray) -> dict[str, float]:
        return {**self.fixed, **{n: float(v) for n, v in zip(self.free, x * self.scale)}}

    def _residual(self, sims: list[np.ndarray]) -> np.ndarray:
        return np.concatenate([(s - run.q)[m] for s, run, m in zip(sims, self.runs, self.masks)])

    def residual(self, x: np.ndarray) -> np.ndarray:
        return self._residual(simulate_batch(self.friction, self.runs, [self.values(x)], self.substeps)[0])

    def jacobian(self, x: np.ndarray, upper: np.ndarray) -> np.ndarray:
        """Forward differences, every parameter in one batched run (steps flipped at an upper bound).

        The step is :data:`FD_STEP` of each scaled parameter: the set-valued friction switches between
        stick and slip, so a step far smaller sees the switching's noise, not the slope (at 1e-4 a 3.5 ms
        delay's fit and its baseline both stalled at 2.6e-3 and 3.1e-3 rad^2 against 5.3e-4 and 9.4e-4)."""
        step = FD_STEP * np.maximum(np.abs(x), 0.1)
        step = np.where(x + step > upper, -step, step)
        sets = [self.values(x)]
        for i in range(x.size):
            xi = x.copy()
            xi[i] += step[i]
            sets.append(self.values(xi))
        sims = simulate_batch(self.friction, self.runs, sets, self.substeps)
        base = self._residual(sims[0])
        return np.column_stack([(self._residual(sims[i + 1]) - base) / step[i] for i in range(x.size)])

    def solve(self, start: Mapping[str, float], max_nfev: int = 60) -> tuple[dict[str, float], dict]:
        lower = np.array([parameter_of(self.friction, n).lower for n in self.free]) / self.scale
        upper = np.array([parameter_of(self.friction, n).upper for n in self.free]) / self.scale
        x0 = np.clip(np.array([start[n] for n in self.free]) / self.scale, lower, upper)
        x0 = np.where(x0 <= lower, lower + 1e-3 * (upper - lower), x0)
        sol = least_squares(
            self.residual,
            x0,
            jac=lambda x: self.jacobian(x, upper),
            bounds=(lower, upper),
            method="trf",
            x_scale="jac",
            max_nfev=max_nfev,
            xtol=1e-8,
            ftol=1e-10,
        )
        info = {
            "status": "converged" if sol.status > 0 else "iteration limit",
            "success": bool(sol.status > 0),
            "iterations": int(sol.nfev),
            "jacobian_evaluations": int(sol.njev),
            "message": str(sol.message),
            "backend": "scipy least_squares (trf), batched finite-difference Jacobian",
        }
        return self.values(sol.x), info


def parameter_of(friction: RotorModel, name: str) -> Parameter:
    """The Parameter ``name`` of the DC motor (kt, R) or of the friction model."""
    table = {p.name: p for p in (*CoulombViscous.parameters, *DCMotor.parameters)}
    return friction.parameter(name) if name in friction.parameter_names() else table[name]


def _known(recordings: Sequence[Recording]) -> dict[str, float]:
    known: dict[str, float] = {}
    for rec in recordings:
        for name, value in known_values(rec.meta, rec.label).items():
            if name in known and not math.isclose(known[name], value, rel_tol=1e-9):
                raise FitError(f"servo recordings disagree on the known {name} ({known[name]:g} and {value:g})")
            known[name] = value
    return known


STRIBECK_GRID = np.geomspace(0.05, 5.0, 15)  # rad/s, Stribeck velocities tried by the equation-error start


def moving_speed(rec: Recording) -> np.ndarray:
    """The measured speed smoothed over 15 samples [rad/s] (the raw one for a short log)."""
    return savgol_filter(rec.qd, 15, 2) if rec.n >= 15 else np.asarray(rec.qd, float)


def cogging_harmonics(recordings: Sequence[Recording]) -> list[int]:
    """Harmonics of :data:`COGGING_HARMONICS` with two cycles or more within the angle span the servo moves over."""
    moving = [np.asarray(r.q, float)[np.abs(moving_speed(r)) > 0.05] for r in recordings if r.n >= 15]
    span = max([float(np.ptp(q)) for q in moving if q.size], default=0.0)
    return [n for n in COGGING_HARMONICS if n * span >= 2.0 * 2.0 * math.pi]


def equation_error_start(
    recordings: Sequence[Recording], runs: Sequence[ServoRun], effects: Sequence[str] = ()
) -> dict[str, float] | None:
    """kt, R, J, Dc, Dv (and the effects' values) from linear least squares on the equation of motion, or None.

    With the voltage the firmware applied (``tau_cmd`` [V], rebuilt from the measured state), the
    measured speed and its smoothed derivative, on moving samples:

        J*qdd - (kt/R)*V + (kt^2/R)*c*qd + Dv*qd + Dc*sign(qd) [+ (Ds - Dc)*exp(-(qd/ws)^2)*sign(qd)]
              [+ Kl*(kt/R)*|V|*sign(qd)] [+ Db*[V*qd < 0]*sign(qd)] [+ Dc_rate*t*sign(qd)]
              [- a*sin(n*q) - b*cos(n*q)] = -J_rig*qdd - m_eff*g*l*sin(q)

    is linear in (J, kt/R, kt^2/R, Dv, Dc, Ds - Dc, Kl*kt/R, Db, Dc_rate, a, b) for a given Stribeck
    velocity ws and cogging harmonic n, taken from :data:`STRIBECK_GRID` and :func:`cogging_harmonics`
    by the smallest residual; ``c`` is 1 while current flows, ``t`` the time from the recording's start.
    A starting point only: the Coulomb term's sign near rest and the differentiated noise bias it.
    """
    cols, rhs = [], []
    for rec, run in zip(recordings, runs):
        if rec.n < 31:
            continue
        qd = moving_speed(rec)
        qdd = savgol_filter(np.gradient(qd, rec.t), 15, 2)
        c = np.where(np.asarray(rec.torque_enable) > 0.5, 1.0, 1.0 if run.brakes else 0.0)
        moving = np.abs(qd) > 0.05
        base = [qdd, -rec.tau_cmd, c * qd, qd, np.sign(qd)]
        if "load_dependent_friction" in effects:
            base.append(np.abs(rec.tau_cmd) * np.sign(qd))
        if "backdrive_asymmetry" in effects:
            base.append((rec.tau_cmd * np.sign(qd) < 0.0) * np.sign(qd))
        if "friction_drift" in effects:
            base.append((rec.t - rec.t[0]) * np.sign(qd))
        cols.append((np.column_stack(base)[moving], qd[moving], np.asarray(rec.q, float)[moving]))
        rhs.append((-run.rig_inertia * qdd - run.gravity_moment * np.sin(rec.q))[moving])
    if not cols:
        return None
    A, b = np.vstack([a for a, _, _ in cols]), np.concatenate(rhs)
    v, q = np.concatenate([x for _, x, _ in cols]), np.concatenate([x for _, _, x in cols])
    if A.shape[0] < 50 or not np.all(np.isfinite(A)) or not np.all(np.isfinite(b)):
        return None
    harmonics = cogging_harmonics(recordings) if "cogging" in effects else [None]
    best: tuple[float, np.ndarray, float | None, int | None] | None = None
    for ws in STRIBECK_GRID if "stribeck" in effects else [None]:
        for n in harmonics or [None]:
            extra = [] if ws is None else [np.exp(-((v / ws) ** 2)) * np.sign(v)]
            extra += [] if n is None else [-np.sin(n * q), -np.cos(n * q)]
            M = np.column_stack([A, *extra])
            sol, *_ = np.linalg.lstsq(M, b, rcond=None)
            cost = float(np.sum((M @ sol - b) ** 2))
            if best is None or cost < best[0]:
                best = (cost, sol, ws, n)
    _, sol, ws, n = best
    J, gain, emf, Dv, Dc = (float(x) for x in sol[:5])
    if not (J > 0 and gain > 0 and emf > 0):
        return None
    kt = emf / gain
    out = {"J": J, "kt": kt, "R": kt / gain, "Dv": Dv, "Dc": Dc}
    k = 5
    if "load_dependent_friction" in effects:
        out["Kl"] = float(sol[k]) / gain
        k += 1
    if "backdrive_asymmetry" in effects:
        out["Db"] = float(sol[k])
        k += 1
    if "friction_drift" in effects:
        out["Dc_rate"] = float(sol[k])
        k += 1
    if ws is not None:
        out.update({"Ds": Dc + float(sol[k]), "ws": float(ws)})
        k += 1
    if n is not None:
        a, c = float(sol[k]), float(sol[k + 1])
        out.update({"amplitude": math.hypot(a, c), "harmonic": float(n), "phase": math.atan2(c, a)})
    return out


def knot_samples(effect: PositionDependentFriction, recordings: Sequence[Recording]) -> np.ndarray:
    """Moving samples within one knot spacing of each friction knot (the samples its value acts on), per knot."""
    counts = np.zeros(effect.knots, int)
    for rec in recordings:
        q = np.asarray(rec.q, float)[np.abs(moving_speed(rec)) > 0.05]
        x = q / (2.0 * math.pi) * effect.knots
        for i in range(effect.knots):
            d = x - i - effect.knots * np.floor((x - i) / effect.knots + 0.5)
            counts[i] += int(np.sum(np.abs(d) < 1.0))
    return counts


def held_values(friction: RotorModel, recordings: Sequence[Recording], start: Mapping[str, float]) -> dict[str, float]:
    """Parameters a servo fit holds instead of fitting: integer ones (a cogging harmonic) at their start, and
    the position-dependent friction knots with fewer than :data:`KNOT_MIN_SAMPLES` moving samples in reach at 0,
    as is the most visited knot (the profile's level is Dc's: with every reached knot free it would trade off
    against Dc)."""
    held: dict[str, float] = {}
    for effect in getattr(friction, "effects", ()):
        for name in getattr(effect, "integer", ()):
            held[name] = float(round(start[name]))
        if isinstance(effect, PositionDependentFriction):
            counts = knot_samples(effect, recordings)
            for i in range(effect.knots):
                if counts[i] < KNOT_MIN_SAMPLES or i == int(np.argmax(counts)):
                    held[f"dDc_{i}"] = 0.0
    return held


def _start(
    friction: RotorModel,
    recordings: Sequence[Recording],
    runs: Sequence[ServoRun],
    known: Mapping[str, float],
    effects: Sequence[str] = (),
) -> dict[str, float]:
    """Starting values: the metadata's, then the equation-error estimate, else BAM's family values, else nominal."""
    family = servo_family(recordings[0].meta["servo"]["family"])
    start = {p.name: p.nominal for p in (*CoulombViscous.parameters, *DCMotor.parameters)}
    start.update(friction.nominal())
    start.update(dict(family.nominal or servo_family("mx64").nominal))
    guess = equation_error_start(recordings, runs, effects) or {}
    integer = {n for e in getattr(friction, "effects", ()) for n in getattr(e, "integer", ())}
    for name, value in guess.items():
        prm = parameter_of(friction, name)
        lo = prm.lower * 10 if prm.lower > 0 and name not in integer else prm.lower  # keep clear of a lower bound
        start[name] = float(np.clip(value, lo, prm.upper))
    start.update(known)
    return start


def _parameters(
    friction: RotorModel,
    reported: RotorModel,
    recordings: Sequence[Recording],
    known: Mapping[str, float],
    effects: Sequence[str],
    warm: Mapping[str, float] | None = None,
) -> tuple[dict[str, float], dict[str, float], list[str], np.ndarray]:
    """(start, fixed values, free names, their scales) of a fit on ``recordings``: the start from them alone, fixed
    the metadata's values and :func:`held_values` (a harmonic in ``warm`` taking the start's place)."""
    start = _start(friction, recordings, [servo_run(r) for r in recordings], known, effects)
    fixed = {**known, **held_values(friction, recordings, {**start, **(warm or {})})}
    free = [n for n in reported.parameter_names() if n not in fixed]
    return start, fixed, free, np.array([parameter_of(friction, n).scale or 1.0 for n in free])


def _condition(run: ServoRun, by: str) -> str:
    if by == "kp":
        return f"{run.kp:g}"
    if not run.trajectory:
        raise FitError(f"{run.label}: --holdout-by trajectory needs the trajectory name in the metadata")
    return run.trajectory


def holdout_split(runs: Sequence[ServoRun], by: str, value: str | None = None) -> tuple[str, list[int], list[int]]:
    """(held-out condition, training run indices, held-out run indices); FitError for a split that cannot be made.

    Without ``value`` the last condition in sorted order is held out (the highest kp); ``value`` may join
    several conditions with ``,`` (``"400,800"``: fit on the other gains, predict those two).
    """
    if by not in HOLDOUT_BY:
        raise FitError(f"--holdout-by is {by!r}; choose from {', '.join(HOLDOUT_BY)}")
    conds = [_condition(r, by) for r in runs]
    distinct = sorted(set(conds), key=lambda c: (float(c), c) if by == "kp" else (0.0, c))
    if len(distinct) < 2:
        raise FitError(
            f"--holdout-by {by} needs recordings at two or more {by} values; all {len(runs)} share {by} {distinct[0]}"
        )
    values = [distinct[-1]] if value is None else [v.strip() for v in str(value).split(",")]
    if by == "kp":
        try:
            values = [f"{float(v):g}" for v in values]
        except ValueError:
            raise FitError(f"--holdout-value {value!r} is not a kp value (number, or several joined by ',')") from None
    for v in values:
        if v not in distinct:
            raise FitError(f"--holdout-value {v} is not among the recordings' {by} values ({', '.join(distinct)})")
    if set(values) >= set(distinct):
        raise FitError(f"--holdout-value {value} holds out every {by} value; nothing is left to train on")
    test = [i for i, c in enumerate(conds) if c in values]
    train = [i for i, c in enumerate(conds) if c not in values]
    return ",".join(values), train, test


def _score(sims: Sequence[np.ndarray], runs: Sequence[ServoRun], masks: Sequence[np.ndarray]) -> dict:
    q = np.concatenate([r.q[m] for r, m in zip(runs, masks)])
    s = np.concatenate([x[m] for x, m in zip(sims, masks)])
    e = nrmse(q, s)
    return {
        "mae_mrad": 1000.0 * float(np.mean(np.abs(s - q))),
        "nrmse": e,
        "fit_percent": fit_percent(e),
        "rmse": float(np.sqrt(np.mean((s - q) ** 2))),
        "n_samples": int(q.size),
    }


def fit_servo_recordings(
    recordings: Sequence[Recording],
    effects: Sequence[str] = (),
    holdout_fraction: float = 0.3,
    holdout_by: str | None = None,
    holdout_value: str | None = None,
    substeps: int = 1,
    note: Callable[[str], None] | None = None,
    warm: Mapping[str, float] | None = None,
) -> tuple[FitResult, ElectricalSetup]:
    """Fit kt, R, J, Dc, Dv (and the ``effects``' parameters) to servo recordings jointly.

    Parameters and 95 % intervals (:func:`sysid.fit.servo_covariance.servo_covariance`) use every sample; the
    hold-out refits on the training part
    (time split by ``holdout_fraction``, or ``holdout_by`` a condition) and scores the simulated
    angle on the rest: ``heldout.mae_mrad`` [mrad], ``nrmse``. The refit is :func:`servo_heldout_fit`,
    started from the training part alone (never from the all-data values, which saw the held-out
    samples). ``warm`` (e.g. a training-part fit's values) is a further start of the all-data fit; the
    solver starts from whichever start costs least.
    """
    recordings = list(recordings)
    if not recordings:
        raise FitError("no servo recordings to fit")
    friction, reported = servo_models(effects)
    runs = [servo_run(r) for r in recordings]
    if holdout_by is not None:  # a split that cannot be made stops before the fit
        holdout_split(runs, holdout_by, holdout_value)
    families = {r.meta["servo"]["family"] for r in recordings}
    if len({servo_family(f).name for f in families}) > 1:
        raise FitError(f"servo recordings of different families ({', '.join(sorted(families))}); fit them separately")
    known = _known(recordings)
    # warm's harmonic is the one its training fit was scored with
    start, fixed, free, scale = _parameters(friction, reported, recordings, known, effects, warm)
    every = [np.ones(r.t.size, bool) for r in runs]
    if not any(np.any(r.enable < 0.5) for r in runs) and "kt" in free and "R" in free and note:
        note(
            "servo fit: no torque-off phase in the recordings, so kt^2/R (back-EMF) and Dv are told apart only "
            "weakly (wide kt, R intervals); add a lift_and_drop run or the resistance to the metadata"
        )

    t0 = time.perf_counter()
    full = _Problem(friction, runs, every, free, dict(fixed), scale, substeps)
    starts = delay_starts(start, free) + ([{**start, **warm}] if warm else [])
    values, info = full.solve(_ranked(full, starts)[0][1] if len(starts) > 1 else start)
    info["held"] = {n: v for n, v in fixed.items() if n not in known}  # held, not fitted (not from metadata)
    if not info["success"] and note:
        note(f"servo fit: the solver stopped at its evaluation limit ({info['iterations']}) before converging")
    if not all(math.isfinite(v) for v in values.values()):
        raise SolverError("the servo fit diverged (non-finite parameters); check the recordings' units")
    r_full = full.residual(np.array([values[n] for n in free]) / scale)
    J = full.jacobian(np.array([values[n] for n in free]) / scale, np.full(len(free), np.inf))
    step = 2.0 * math.pi / servo_family(recordings[0].meta["servo"]["family"]).counts_per_rev  # rad per count
    cov, sigma, z95 = servo_covariance(r_full, J, [run.q for run in runs], [run.t for run in runs], step)
    cov = np.diag(scale) @ cov @ np.diag(scale)
    if not np.all(np.isfinite(cov)):
        raise SolverError("the servo fit's covariance is not finite; the excitation does not identify the parameters")
    sims = simulate_batch(friction, runs, [values], substeps)[0]
    elapsed = time.perf_counter() - t0

    params: dict[str, ParamEstimate] = {}
    for name in reported.parameter_names():
        prm = parameter_of(friction, name)
        if name in free:
            i = free.index(name)
            std = float(math.sqrt(max(cov[i, i], 0.0)))
        else:
            std = 0.0
        v = float(values[name])
        params[name] = ParamEstimate(name, v, std, (v - z95 * std, v + z95 * std), prm.units)

    heldout = {"fraction": holdout_fraction}  # no hold-out
    if holdout_by is not None or 0.0 < holdout_fraction < 1.0:  # refitted on the training part alone
        heldout = servo_heldout_fit(recordings, effects, holdout_fraction, holdout_by, holdout_value, substeps).heldout
    score = _score(sims, runs, every)
    metrics = {
        "n_samples": score["n_samples"],
        "n_recordings": len(runs),
        "output": "q",
        "rmse": score["rmse"],
        "sigma": sigma,
        "nrmse": score["nrmse"],
        "fit_percent": score["fit_percent"],
        "mae_mrad": score["mae_mrad"],
        "fit_time_s": elapsed,
    }
    traces = [
        {"recording": rec, "t": run.t, "q": run.q, "q_sim": s, "goal": rec.goal_position}
        for rec, run, s in zip(recordings, runs, sims)
    ]
    result = FitResult(
        model=reported.name,
        params=params,
        metrics=metrics,
        solver=info,
        heldout=heldout,
        whiteness=whiteness(r_full),
        traces=traces,
    )
    supplies = [float(np.median(r.supply)) for r in runs]
    for message in family_warnings(result.values(), recordings[0].meta["servo"]["family"], max(supplies)):
        if note:
            note(message)
    setup = ElectricalSetup(
        model=reported,
        free=free,
        fixed=dict(known),
        initial=start,
        inputs=["servo"],
        supply_voltage=max(supplies),
    )
    return result, setup


def _holdout_parts(
    runs: list[ServoRun], fraction: float, by: str | None, value: str | None
) -> tuple[list[ServoRun], list[np.ndarray], list[ServoRun], list[np.ndarray], dict] | None:
    """(training runs, their masks, held-out runs, their masks, the block's description), or None for no hold-out."""
    if by is not None:
        cond, train, test = holdout_split(runs, by, value)
        train_runs, test_runs = [runs[i] for i in train], [runs[i] for i in test]
        train_masks = [np.ones(r.t.size, bool) for r in train_runs]
        test_masks = [np.ones(r.t.size, bool) for r in test_runs]
        return (
            train_runs,
            train_masks,
            test_runs,
            test_masks,
            {"by": by, "value": cond, "recordings": [r.label for r in test_runs]},
        )
    if 0.0 < fraction < 1.0:
        train_masks = [r.t < (1.0 - fraction) * r.t[-1] for r in runs]
        test_masks = [~m for m in train_masks]
        return (
            runs,
            train_masks,
            runs,
            test_masks,
            {"by": "time", "fraction": fraction, "recordings": [r.label for r in runs]},
        )
    return None


def _heldout_fit(
    friction: RotorModel,
    runs: list[ServoRun],
    free: list[str],
    fixed: dict[str, float],
    scale: np.ndarray,
    substeps: int,
    values: Mapping[str, float],
    fraction: float,
    by: str | None,
    value: str | None,
    max_nfev: int = 60,
) -> tuple[dict, np.ndarray]:
    """(held-out block, training residual q_sim - q [rad] at the training fit)."""
    parts = _holdout_parts(runs, fraction, by, value)
    if parts is None:
        return {"fraction": fraction}, np.zeros(0)
    train_runs, train_masks, test_runs, test_masks, out = parts
    problem = _Problem(friction, train_runs, train_masks, free, dict(fixed), scale, substeps)
    train_values, info = problem.solve(values, max_nfev)
    if train_runs is test_runs:  # a time split: the same runs, scored on their tails
        train_sims = test_sims = simulate_batch(friction, train_runs, [train_values], substeps)[0]
    else:
        sims = simulate_batch(friction, [*train_runs, *test_runs], [train_values], substeps)[0]
        train_sims, test_sims = sims[: len(train_runs)], sims[len(train_runs) :]
    out.update(_score(test_sims, test_runs, test_masks))
    out["fraction"] = out.get("fraction", out["n_samples"] / sum(r.t.size for r in runs))
    out["per_recording"] = [
        {"recording": r.label, "mae_mrad": 1000.0 * float(np.mean(np.abs(s - r.q)[m]))}
        for r, s, m in zip(test_runs, test_sims, test_masks)
    ]
    out["train_params"] = train_values
    out["train_solver"] = info["status"]
    residual = np.concatenate([(s - r.q)[m] for s, r, m in zip(train_sims, train_runs, train_masks)])
    return out, residual


def _start_costs(
    friction: RotorModel,
    runs: list[ServoRun],
    free: list[str],
    fixed: dict[str, float],
    scale: np.ndarray,
    substeps: int,
    starts: Sequence[Mapping[str, float]],
    fraction: float,
    by: str | None,
    value: str | None,
) -> list[tuple[float, dict[str, float]]]:
    """(training cost, start clipped to the bounds) of every start, lowest first (one batched simulation)."""
    parts = _holdout_parts(runs, fraction, by, value)
    if parts is None:
        return [(0.0, dict(st)) for st in starts]
    return _ranked(_Problem(friction, parts[0], parts[1], free, dict(fixed), scale, substeps), starts)


def _ranked(problem: _Problem, starts: Sequence[Mapping[str, float]]) -> list[tuple[float, dict[str, float]]]:
    """(cost on the problem's samples, start clipped to the bounds) of every start, lowest first (one batch)."""
    lower = np.array([parameter_of(problem.friction, n).lower for n in problem.free])
    upper = np.array([parameter_of(problem.friction, n).upper for n in problem.free])
    sets = [
        problem.values(np.clip(np.array([st[n] for n in problem.free]), lower, upper) / problem.scale) for st in starts
    ]
    sims = simulate_batch(problem.friction, problem.runs, sets, problem.substeps)
    costs = [float(np.sum(problem._residual(sm) ** 2)) for sm in sims]
    scored = [(c if math.isfinite(c) else math.inf, st) for c, st in zip(costs, sets)]
    return sorted(scored, key=lambda cs: cs[0])


def delay_starts(start: Mapping[str, float], free: Sequence[str]) -> list[dict[str, float]]:
    """``start`` and, when the delay is fitted, copies at each delay of :data:`DELAY_STARTS` (the cost of a delay
    is not convex over several firmware ticks)."""
    if "delay" not in free:
        return [dict(start)]
    return [dict(start), *({**start, "delay": d} for d in DELAY_STARTS)]


def training_recordings(
    recordings: Sequence[Recording], runs: Sequence[ServoRun], fraction: float, by: str | None, value: str | None
) -> list[Recording]:
    """The recordings a held-out fit trains on: those not at the held-out condition, or each one's head before
    the held-out tail (all of them when there is no hold-out)."""
    if by is not None:
        _, train, _ = holdout_split(runs, by, value)
        return [recordings[i] for i in train]
    if 0.0 < fraction < 1.0:
        return [rec.slice(0, int(np.sum(run.t < (1.0 - fraction) * run.t[-1]))) for rec, run in zip(recordings, runs)]
    return list(recordings)


@dataclass
class HeldoutFit:
    """A servo model fitted on the training part only and scored on the held-out part."""

    effects: tuple[str, ...]
    heldout: dict  # as FitResult.heldout: by, value, recordings, mae_mrad [mrad], nrmse, ..., train_params
    train_residual: np.ndarray  # q_sim - q on the training samples [rad], at the training fit
    n_free: int  # parameters fitted


def servo_heldout_fit(
    recordings: Sequence[Recording],
    effects: Sequence[str] = (),
    holdout_fraction: float = 0.3,
    holdout_by: str | None = None,
    holdout_value: str | None = None,
    substeps: int = 1,
    warm: Mapping[str, float] | None = None,
    max_nfev: int = 60,
) -> HeldoutFit:
    """Fit kt, R, J, Dc, Dv and the ``effects`` on the training part only (no all-data fit, no intervals).

    The hold-out is that of :func:`fit_servo_recordings`. The fit starts from the equation-error start
    of the training part alone (:func:`training_recordings`; so are the held values: a cogging
    harmonic, the friction knots reached) or from ``warm`` (e.g. the nested baseline's training
    values with the effect at its null: the baseline itself) completed by it, whichever has the
    lower training cost; when the fit ends above the other start's cost it is solved from there too
    and the lower kept, so a nested model never fits the training part worse than ``warm``. The cheap screen a diagnosis
    runs on every candidate (``max_nfev`` caps its solver's evaluations).
    """
    recordings = list(recordings)
    if not recordings:
        raise FitError("no servo recordings to fit")
    friction, reported = servo_models(effects)
    runs = [servo_run(r) for r in recordings]
    known = _known(recordings)
    train = training_recordings(recordings, runs, holdout_fraction, holdout_by, holdout_value)
    start, fixed, free, scale = _parameters(friction, reported, train, known, effects)  # no held-out sample in it
    split = (holdout_fraction, holdout_by, holdout_value)
    starts = [(0.0, start)]
    candidates = [start, *delay_starts({**start, **warm}, free)] if warm else delay_starts(start, free)
    if len(candidates) > 1:
        starts = _start_costs(friction, runs, free, fixed, scale, substeps, candidates, *split)
    heldout, residual = _heldout_fit(friction, runs, free, fixed, scale, substeps, starts[0][1], *split, max_nfev)
    for cost, other in starts[1:]:  # a fit that ends above another start's cost: solve from that start too
        if float(residual @ residual) > cost:
            alt, alt_residual = _heldout_fit(friction, runs, free, fixed, scale, substeps, other, *split, max_nfev)
            if float(alt_residual @ alt_residual) < float(residual @ residual):
                heldout, residual = alt, alt_residual
    if "mae_mrad" not in heldout:
        raise FitError("a held-out fit needs a hold-out: holdout_by a condition or 0 < holdout_fraction < 1")
    if not all(math.isfinite(v) for v in heldout["train_params"].values()):
        raise SolverError("the servo fit diverged (non-finite parameters); check the recordings' units")
    return HeldoutFit(tuple(effects), heldout, residual, len(free))


def servo_breakaway(result: FitResult, effects: Sequence[str] = ()) -> dict:
    """The breakaway block of a servo fit: the fitted model's breakaway torques [N m] (no ramp to detect it from)."""
    friction, _ = servo_models(effects)
    values = {k: v for k, v in result.values().items() if k in friction.parameter_names()}
    pos, neg = friction.breakaway(values)
    return {
        d: {"tau": tau, "tau_spread": None, "n_events": 0, "events": [], "source": "fitted model (servo closed loop)"}
        for d, tau in (("pos", pos), ("neg", neg))
    }


FAMILY_FACTOR = 3.0  # a fitted stall torque or R beyond this factor of the family's nominal (either way) is warned


def family_warnings(values: Mapping[str, float], family: str, supply: float, who: str = "servo fit") -> list[str]:
    """Warnings where the fitted motor is implausible for its servo family: stall torque kt*supply/R [N m] or
    R [ohm] more than :data:`FAMILY_FACTOR` times (or under 1/FAMILY_FACTOR of) the family's nominal
    (:data:`tribology.servo.SERVO_FAMILIES`); none for a family without nominal values. ``supply`` [V]; ``who``
    starts each line (the fit that was made)."""
    spec = servo_family(family)
    nominal = dict(spec.nominal)
    kt, R = values.get("kt"), values.get("R")
    if "kt" not in nominal or "R" not in nominal or kt is None or R is None or not R > 0:
        return []
    checks = (
        ("stall torque kt*vin/R", kt * supply / R, nominal["kt"] * supply / nominal["R"], "N m"),
        ("R", R, nominal["R"], "ohm"),
    )
    out = []
    for what, v, ref, unit in checks:
        ratio = v / ref
        if not 1.0 / FAMILY_FACTOR <= ratio <= FAMILY_FACTOR:
            out.append(
                f"{who}: fitted {what} = {v:.4g} {unit} (at {supply:g} V) is {ratio:.3g}x the {spec.name}'s "
                f"nominal {ref:.4g} {unit} (kt {nominal['kt']:.4g} N m/A, R {nominal['R']:.4g} ohm): check the log's "
                "units (speed in rad/s, positions and goals in rad) and the servo family"
            )
    return out


def servo_summary(result: FitResult, setup: ElectricalSetup, recordings: Sequence[Recording]) -> dict:
    """The report's ``servo`` block: the closed-loop equation, family, gains, rig, trajectories."""
    runs = [servo_run(r) for r in recordings]
    return {
        "equation": EQUATION,
        "family": servo_family(recordings[0].meta["servo"]["family"]).name,
        "kp": sorted({r.kp for r in runs}),
        "trajectories": sorted({r.trajectory for r in runs if r.trajectory}),
        "firmware_hz": sorted({1.0 / r.h for r in runs}),
        "rig": recordings[0].meta.get("rig", {"kind": "wheel"}),
        "output": "q (position, rad)",
        "electrical": electrical_summary(result, setup),
    }


def servo_table(motor: str, result: FitResult) -> str:
    """Human-readable result table of a servo fit (position output, MAE in mrad)."""
    m = result.metrics
    lines = [
        f"motor {motor}  model {result.model}  servo closed loop  ({m['n_samples']} samples, "
        f"{m['n_recordings']} recording(s))",
        f"  {'param':<6}{'value':>12}{'95% CI':>28}  units",
    ]
    for name, p in result.params.items():
        lines.append(f"  {name:<6}{p.value:>12.5g}   [{p.ci95[0]:>11.5g}, {p.ci95[1]:>11.5g}]  {p.units}")
    lines.append(f"  position: MAE {m['mae_mrad']:.3f} mrad, NRMSE {m['nrmse']:.4f}, RMSE {m['rmse']:.4g} rad")
    ho = result.heldout
    if "mae_mrad" in ho:
        what = (
            f"last {ho['fraction']:.0%} of each recording"
            if ho["by"] == "time"
            else f"{ho['by']} {ho['value']}: {len(ho['recordings'])} recording(s)"
        )
        lines.append(
            f"  held-out ({what}): MAE {ho['mae_mrad']:.3f} mrad  NRMSE {ho['nrmse']:.4f}  "
            f"fit {ho['fit_percent']:.2f} %"
        )
    lines.append(
        f"  solver: {result.solver['status']}, {result.solver['iterations']} evaluations, fit {m['fit_time_s']:.2f} s"
    )
    return "\n".join(lines)
