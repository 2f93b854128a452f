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
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field

import numpy as np

from sysid.diagnosis.electrical import torque_equivalent
from sysid.diagnosis.proposals import propose
from sysid.diagnosis.residuals import Residuals, locate, residuals
from sysid.diagnosis.scoring import (
    Candidate,
    DelayScan,
    Split,
    candidate_model,
    fit_joint,
    parallel_map,
    run_candidates,
    score_candidate,
    screen_joint,
    time_split,
    worker_pool,
)
from sysid.diagnosis.starts import EquationErrorData, equation_error_data, presliding_evidence, starting_points
from sysid.diagnosis.testability import coverage, effect_size, testability
from sysid.diagnosis.thresholds import (
    BIC_MARGIN,
    CANDIDATE_ITERATIONS,
    CANDIDATE_TOL,
    EXPLAINED_EXCESS,
    MAX_EFFECTS,
    MIN_EFFECT_SIZE,
    MIN_RELATIVE_GAIN,
    NOISE_PASSES,
    PREDICTABLE_RESIDUAL,
    SCREEN_ITERATIONS,
    SCREEN_KEEP,
    STRUCTURED_EXCESS,
    TIMING_OFFSET_SAMPLES,
    TWO_PI,
)
from sysid.fit.metrics import whiteness
from sysid.fit.noise import NoiseModel, estimate_noise
from sysid.fit.problem import OutputErrorProblem, equation_error_guess, noise_level
from sysid.recording.base import Recording
from tribology import (
    EFFECT_NAMES,
    CoulombViscous,
    Effect,
    effect_by_name,
)
from tribology.errors import FitError


@dataclass
class Diagnosis:
    report: dict
    baseline: Candidate
    final: Candidate
    residual_before: Residuals
    residual_after: Residuals
    candidates: list[Candidate] = field(default_factory=list)
    split: Split | None = None  # the time split the scores were made on


def _accept(new: Candidate, old: Candidate) -> tuple[bool, float, float]:
    """BIC gain on training data, a held-out likelihood-ratio gain penalised like BIC, and a 2 % practical gain."""
    d_bic = new.bic - old.bic
    dk = max(new.k - old.k, 1)
    ho_gain = new.n_test * math.log(old.white_test / max(new.white_test, 1e-300)) - dk * math.log(new.n_test)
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


WHEEL_BACKDRIVE = (
    "not a candidate for a torque-driven motor: with no load (no gravity, no external torque) the motor is "
    "back-driven only while its torque brakes the wheel, which load_dependent_friction tests; diagnose the servo "
    "on a pendulum (ballbot diagnose on servo logs) for the back-drive quadrants"
)

RELATED = {
    "stribeck": ("near_zero_velocity", "stuck", "time", "acceleration"),
    "coulomb_asymmetry": ("direction",),
    "cogging": ("position_periodic", "frequency"),
    "latency": ("input_lag", "acceleration", "reversal"),
    "deadzone": ("reversal", "near_zero_velocity", "direction"),
    "friction_drift": ("time_trend", "time"),
    "lugre": ("stuck", "near_zero_velocity"),
    "position_dependent_friction": ("position_arc", "position_periodic"),
    "load_dependent_friction": ("reversal", "acceleration"),
}


def _per_recording(x: np.ndarray, w: np.ndarray, recordings: Sequence[Recording]) -> list[np.ndarray]:
    """Split a residual over ``split.full`` (one segment per recording) into the usable samples of each recording."""
    out, i = [], 0
    for r in recordings:
        out.append(x[i : i + r.n][w[i : i + r.n]])
        i += r.n
    return out


def _train_mask(split, recordings: Sequence[Recording]) -> np.ndarray:
    """True on the samples of ``split.full`` (recordings back to back) that belong to a training segment."""
    offsets = dict(zip((id(r) for r in recordings), _starts(recordings)))
    mask = np.zeros(sum(r.n for r in recordings), bool)
    for r, a, b in split.train:
        mask[offsets[id(r)] + a : offsets[id(r)] + b] = True
    return mask


def _temperatures(recordings: Sequence[Recording]) -> np.ndarray | None:
    if all(r.temp_c is None for r in recordings):
        return None
    return np.concatenate([r.temp_c if r.temp_c is not None else np.full(r.n, 25.0) for r in recordings])


def _starts(recordings: Sequence[Recording]) -> list[int]:
    return list(np.cumsum([0] + [r.n for r in recordings[:-1]]))


def _testability_job(args) -> tuple[bool, str, float]:
    return testability(*args)


def _greedy(
    baseline: Candidate,
    fitted: list[Candidate],
    split,
    combos: dict[tuple[str, ...], Candidate],
    workers: int,
    large: Callable[[Candidate], bool],
) -> tuple[Candidate, list[tuple[Candidate, Candidate]]]:
    """Forward selection; each joint fit is cached.

    The best accepted single effect (held out) comes first; then every other fitted candidate is
    fitted jointly with the model so far (in parallel), and the best joint model that passes the
    acceptance rule against it is kept, until none passes or ``MAX_EFFECTS`` are in. ``large`` says
    whether a model's last effect is large enough to be physics (a few percent of a typical size).
    """
    singles = sorted([c for c in fitted if _accept(c, baseline)[0] and large(c)], key=lambda c: c.rss_test)
    if not singles:
        return baseline, []
    current, steps = singles[0], [(baseline, singles[0])]
    while len(steps) < MAX_EFFECTS:
        todo = []
        # every fitted candidate, not only those accepted alone: a second effect can be masked by the first
        # (a dead band under a strong friction drift helps nothing until the drift is in the model)
        for cand in sorted(fitted, key=lambda c: c.rss_test):
            effect = cand.effects[0]
            if not _composable(effect, current.effects):
                continue
            key = tuple(e.name + getattr(e, "driver", "") for e in (*current.effects, effect))
            if key not in combos:
                start = {**current.values, **{k: v for k, v in cand.values.items() if k not in current.values}}
                todo.append((key, [*current.effects, effect], start))
        # a short screening fit of every joint model, then full fits of the best few (by training residual),
        # in one batch with a refit of the model so far from the best joint fit's values: the gain must come
        # from the new effect, not from a better optimum of the model before it
        screened = screen_joint([(e, s) for _, e, s in todo], split, workers, SCREEN_ITERATIONS)
        best_few = sorted(range(len(todo)), key=lambda i: screened[i][0])[:SCREEN_KEEP]
        refit_key = ("refit", *_key(current))
        batch = [(todo[i][1], screened[i][1]) for i in best_few]
        if best_few and refit_key not in combos:
            joint = screened[best_few[0]][1]  # (a joint model that replaces Dc has none: keep the current one)
            batch.append((list(current.effects), {k: joint.get(k, v) for k, v in current.values.items()}))
        full = fit_joint(batch, split, workers)
        for i, combo in zip(best_few, full):
            combos[todo[i][0]] = combo
        if len(full) > len(best_few):
            combos[refit_key] = full[-1]
        refit = combos.get(refit_key)
        if refit is not None and refit.rss_train < current.rss_train:
            refit.rescore(split.noise)
            current = refit
        screened_out = {todo[i][0] for i in range(len(todo)) if i not in best_few}
        keys = [k for k in combos if len(k) == len(current.effects) + 1 and k[:-1] == _key(current)]
        passing = [
            combos[k] for k in keys if k not in screened_out and _accept(combos[k], current)[0] and large(combos[k])
        ]
        best = min(passing, key=lambda c: c.rss_test) if passing else None
        if best is None:
            break
        steps.append((current, best))
        current = best
    return current, steps


def _composable(effect: Effect, effects: Sequence[Effect]) -> bool:
    """Can ``effect`` join ``effects`` in one model (not twice, no shared replaced parameter, no conflict)?"""
    return not any(
        effect.name == e.name
        or set(effect.replaces) & set(e.replaces)
        or effect.name in e.conflicts
        or e.name in effect.conflicts
        for e in effects
    )


def _key(cand: Candidate) -> tuple[str, ...]:
    return tuple(e.name + getattr(e, "driver", "") for e in cand.effects)


def _timing_offset(delay: float, dt: float) -> dict:
    """A negative fitted delay is a logging offset (states that lead their commands), not physics."""
    samples = delay / dt
    return {
        "effect": "timing_offset",
        "params": {"delay": delay, "samples": round(samples, 2)},
        "fix": (
            f"each row's state already shows that row's command ({-samples:.1f} samples early): your logger pairs each "
            "command with the reply it caused; pair it with the reply before it (shift the states one row later), "
            "or record the state before sending the command"
        ),
        "mjcf": "none: a recording offset, not physics (no actuator delay is written)",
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
    workers = min(os.cpu_count() or 1, 2) if workers is None else workers
    with worker_pool(workers):  # one set of worker processes for every parallel step
        return _diagnose(recordings, initial, holdout, effects, log, workers)


@dataclass
class _Baseline:
    """The nominal Coulomb + viscous + inertia model on the time split, and what its residual shows."""

    recordings: list[Recording]  # torque-equivalent (a DC motor's voltage as kt/R*V [N m])
    electrical: dict | None  # a DC motor's electrical constants, None for a torque-commanded one
    split: Split
    dt: float  # median sample period [s]
    sigma_white: float  # white velocity noise level [rad/s]
    candidate: Candidate  # the fitted baseline, scored under the noise model
    values: dict[str, float]  # its J [kg m^2], Dc [N m], Dv [N m s/rad]
    residual: Residuals  # of the baseline over all data
    window: int  # samples per noise-statistics window (1 s, at least 200)
    noise: NoiseModel  # velocity noise model: from the baseline's residual, re-estimated by the selection
    ee: EquationErrorData  # equation-error regressors of the training part
    mismatch: list[dict]  # where the baseline residual departs from the noise (:func:`locate`)
    coverage: dict  # what the recordings excite (:func:`coverage`)

    def large(self, c: Candidate) -> bool:
        """Is the last effect of ``c`` large enough to be physics (a few percent of a typical size)?"""
        return effect_size(c.effects[-1], c.values, self.values, self.coverage) >= MIN_EFFECT_SIZE


def _diagnose(recordings, initial, holdout, effects, log, workers) -> Diagnosis:
    t_start = time.perf_counter()
    say = log or (lambda msg: None)
    b = _baseline(recordings, initial, holdout, say)
    jobs, lugre_job, tested, not_tested = _plan(b, effects, workers)
    fitted, snrs = _fit_candidates(b, jobs, lugre_job, workers)
    final, steps = _select(b, fitted, workers, say)
    tested += [_tested_row(b, cand, snrs[id(cand)], say) for cand in fitted]
    final_model = candidate_model(final.effects)
    res1 = residuals(final_model, final.values, b.split.full) if final.effects else b.residual
    verdict, ex0, ex1, proposals, remaining = _verdict(b, final, res1)
    findings, partial = _findings(b, steps, final, verdict)
    base_vals, electrical = b.values, b.electrical
    report = {
        "schema": "ballbot-sysid/diagnosis/1",
        "verdict": verdict,
        "baseline": {"model": "coulomb_viscous", "params": base_vals, "heldout_nrmse": b.candidate.nrmse_test},
        "final_model": {"model": final.name, "params": final.values, "heldout_nrmse": final.nrmse_test},
        "noise_qd": b.noise.sigma,
        "noise_model": b.noise.to_json(),
        "excess_variance": {"baseline": ex0, "final": ex1},
        "mismatch": b.mismatch if verdict != "unexplained" or not final.effects else remaining,
        "mismatch_baseline": b.mismatch,
        "findings": findings,
        "partial": partial,
        "proposals": proposals,
        **(
            {"electrical": {**electrical, "Dv_friction": base_vals["Dv"] - electrical["back_emf_damping"]}}
            if electrical
            else {}
        ),
        "tested": tested,
        "not_tested": not_tested,
        "coverage": b.coverage,
        "holdout_fraction": holdout,
        "time_s": time.perf_counter() - t_start,
    }
    return Diagnosis(report, b.candidate, final, b.residual, res1, fitted, b.split)


def _baseline(
    recordings: Sequence[Recording], initial: Mapping[str, float] | None, holdout: float, say: Callable[[str], None]
) -> _Baseline:
    """The baseline fitted on the training part of the time split (``holdout``: the held-out share), its
    residual, the noise model estimated from it, and where the residual departs from that noise."""
    recordings = list(recordings)
    if not recordings:
        raise FitError("no recordings to diagnose")
    recordings, electrical = torque_equivalent(recordings)  # a DC motor's voltage becomes kt/R*V [N m]
    split = time_split(recordings, holdout)
    sigma_white = float(np.median([noise_level(r.qd) for r in recordings]))
    dt = float(np.median([r.dt for r in recordings]))
    train_slices = [r.slice(a, b) for r, a, b in split.train]
    start = dict(initial) if initial else equation_error_guess(train_slices, CoulombViscous())
    baseline = score_candidate([], [start], split)
    base_vals = {k: baseline.values[k] for k in ("J", "Dc", "Dv")}
    res0 = residuals(CoulombViscous(), base_vals, split.full)
    window = max(int(round(1.0 / dt)), 200)  # noise statistics over 1 s windows
    noise = estimate_noise(_per_recording(res0.free_run, res0.w, recordings), window=window)
    split.noise = noise
    sigma = noise.sigma  # first estimate, from the nominal model's residual
    baseline.rescore(noise)  # its likelihood under the noise model
    say(
        f"baseline coulomb_viscous: held-out NRMSE {baseline.nrmse_test:.4f}; velocity noise {noise.kind} "
        f"{noise.params or ''} sigma {sigma:.4g} rad/s"
    )
    ee = equation_error_data(train_slices, sigma_white)
    mismatch = locate(res0, sigma, dt)
    cov = coverage(recordings, sigma)
    return _Baseline(
        recordings, electrical, split, dt, sigma_white, baseline, base_vals, res0, window, noise, ee, mismatch, cov
    )


def _plan(b: _Baseline, effects: Sequence[str], workers: int) -> tuple[list[tuple], tuple | None, list, list]:
    """What the recordings can test (checked in parallel) and the fit of every testable candidate: (fit jobs,
    the LuGre job or None (it starts from the Stribeck fit), rows of candidates tested without a fit, rows of
    the candidates not tested)."""
    base_vals, split, sigma, dt = b.values, b.split, b.noise.sigma, b.dt
    full_base = OutputErrorProblem(CoulombViscous(), split.full, ["J", "Dc", "Dv"], {})
    nominal_jac = full_base.residuals(base_vals)[1]
    base_sim = b.residual.sim  # the same free run of the baseline over all data
    tested, not_tested = [], []
    jobs: list[tuple[Effect, list[dict], int, int, float]] = []
    lugre_job = None
    candidates = _candidate_effects(effects, b.recordings)
    if tuple(effects) == EFFECT_NAMES:
        not_tested.append({"effect": "backdrive_asymmetry", "reason": WHEEL_BACKDRIVE})
    checks = parallel_map(
        _testability_job, [(e, base_vals, split, sigma, b.coverage, nominal_jac, base_sim) for e in candidates], workers
    )
    for effect, (ok, why, snr) in zip(candidates, checks):
        if not ok:
            not_tested.append(
                {
                    "effect": effect.name,
                    "reason": why,
                    **({"variant": effect.driver} if hasattr(effect, "driver") else {}),
                }
            )
            continue
        starts = starting_points(effect, base_vals, b.ee)
        if effect.name == "lugre":
            tstat, sigma0 = presliding_evidence(b.residual, b.sigma_white, dt, base_vals["Dc"])
            if tstat < 6.0:
                tested.append(
                    {
                        "effect": "lugre",
                        "accepted": False,
                        "reason": f"no pre-sliding motion while stuck (t = {tstat:.1f} < 6); not fitted",
                    }
                )
            else:
                lugre_job = (effect, starts, sigma0, snr)
            continue
        if effect.name == "latency":
            starts = DelayScan(base_vals, starts, dt)  # bracketed by a delay scan in the worker (latency_job)
        # one fit from the best screened start where the equation-error scan already pins the
        # nonlinear parameter (harmonic, knot profile); two elsewhere
        single = effect.name in ("position_dependent_friction", "cogging")
        jobs.append((effect, starts, 1 if single else 2, CANDIDATE_ITERATIONS, snr))
    return jobs, lugre_job, tested, not_tested


def _fit_candidates(
    b: _Baseline, jobs: list[tuple], lugre_job: tuple | None, workers: int
) -> tuple[list[Candidate], dict[int, float]]:
    """Every planned candidate fitted and scored (in parallel), LuGre after the others: (fitted candidates, the
    signal-to-noise ratio of a typical-size effect by ``id`` of each)."""
    fitted = list(run_candidates(jobs, b.split, workers))
    snrs = {id(cand): job[4] for cand, job in zip(fitted, jobs)}
    if lugre_job is not None:  # started from the Stribeck fit, so it runs after the others
        effect, starts, sigma0, snr = lugre_job
        by_name = {cand.effects[0].name: cand for cand in fitted}
        if "stribeck" in by_name:
            sv = by_name["stribeck"].values
            starts = [
                {**sv, "Fs": sv["Ds"], "vs": sv["ws"], "sigma0": s0} for s0 in (sigma0, 0.5 * sigma0, 2 * sigma0)
            ] + starts
        lugre = score_candidate([effect], starts, b.split, n_fit=1, max_iter=80, tol=CANDIDATE_TOL)
        fitted.append(lugre)
        snrs[id(lugre)] = snr
    return fitted, snrs


def _select(
    b: _Baseline, fitted: list[Candidate], workers: int, say: Callable[[str], None]
) -> tuple[Candidate, list[tuple[Candidate, Candidate]]]:
    """Greedy selection; the noise model is then re-estimated from the selected model's residual (where a
    correct model leaves only the noise) and the selection repeated under it, until the model stays.

    Returns (the selected model, the (before, after) pair of every accepted step); ``b.noise`` ends as the
    last noise model and every candidate scored under it."""
    combos: dict[tuple[str, ...], Candidate] = {}
    for _ in range(NOISE_PASSES):
        current, steps = _greedy(b.candidate, fitted, b.split, combos, workers, b.large)
        if not current.effects:
            break
        refined = estimate_noise(current.residual_segments(), window=b.window)
        if abs(refined.sigma / b.noise.sigma - 1.0) < 0.05 and refined.kind == b.noise.kind:
            break
        noise = b.noise = b.split.noise = refined
        for cand in [b.candidate, *fitted, *combos.values()]:
            cand.rescore(noise)
        say(f"noise re-estimated from {current.name}: {noise.kind} {noise.params or ''} sigma {noise.sigma:.4g} rad/s")
    return current, steps


def _tested_row(b: _Baseline, cand: Candidate, snr: float, say: Callable[[str], None]) -> dict:
    """The report's row of a fitted single-effect candidate against the baseline (and its log line)."""
    effect = cand.effects[0]
    accepted, d_bic, ho_gain = _accept(cand, b.candidate)
    accepted = accepted and b.large(cand)
    say(
        f"  {cand.name:<30} held-out NRMSE {cand.nrmse_test:.4f}  dBIC {d_bic:9.1f}  held-out gain {ho_gain:9.1f}"
        f"{'  accepted' if accepted else ''}  ({cand.fit_time_s:.1f} s, {cand.iterations} it)"
    )
    return {
        "effect": effect.name,
        "accepted": accepted,
        "heldout_nrmse": cand.nrmse_test,
        "delta_bic": d_bic,
        "heldout_gain": ho_gain,
        "size_vs_typical": effect_size(effect, cand.values, b.values, b.coverage),
        "snr_typical": snr,
        **({"variant": effect.driver} if hasattr(effect, "driver") else {}),
    }


def _verdict(b: _Baseline, final: Candidate, res1: Residuals) -> tuple[str, float, float, list[dict], list[dict]]:
    """(verdict, excess variance of the baseline and of ``final``, the proposals for the residual ``res1`` of
    ``final``, where that residual departs from the noise)."""
    sigma = b.noise.sigma
    res0 = b.residual

    def excess(c: Candidate) -> float:
        return c.rss_test / c.n_test / sigma**2 - 1.0

    ex0, ex1 = excess(b.candidate), excess(final)
    wt0 = whiteness(b.noise.prewhiten(np.where(res0.w, res0.free_run, 0.0), _starts(b.recordings))[res0.w])
    # a coloured residual counts only with some excess: the noise family approximates a real velocity filter
    proposals = propose(res1, _train_mask(b.split, b.recordings), _temperatures(b.recordings), b.dt)
    predictable = sum(p["heldout_gain"] for p in proposals)  # share of the residual torque named terms predict
    structured0 = (
        ex0 > STRUCTURED_EXCESS
        or (wt0["ljung_box_p"] < 1e-6 and ex0 > STRUCTURED_EXCESS / 3)
        or predictable > PREDICTABLE_RESIDUAL
    )
    remaining = locate(res1, sigma, b.dt) if final.effects else b.mismatch
    if not final.effects:
        verdict = "unexplained" if structured0 else "no_missing_physics"
    else:
        verdict = "explained" if ex1 < max(EXPLAINED_EXCESS, 0.3 * ex0) else "unexplained"
    return verdict, ex0, ex1, proposals, remaining


def _findings(
    b: _Baseline, steps: list[tuple[Candidate, Candidate]], final: Candidate, verdict: str
) -> tuple[list[dict], list[dict]]:
    """(findings, partial): one entry per accepted step, findings when the verdict is ``explained``."""
    findings, partial = [], []
    dt = b.dt
    for before, after in steps:
        effect = after.effects[-1]
        related = [m for m in b.mismatch if m["kind"] in RELATED.get(effect.name, ())]
        where = "; ".join(f"{m['kind']}: {m.get('detail', '')}" for m in related) or "no single located region"
        _, d_bic, ho_gain = _accept(after, before)
        entry = {
            "effect": effect.name,
            "params": _effect_params(effect, final.values),  # the joint fit of all accepted effects
            "nominal_params": {k: after.values[k] for k in ("J", "Dc", "Dv") if k in after.values},
            "heldout_nrmse_before": before.nrmse_test,
            "heldout_nrmse_after": after.nrmse_test,
            "evidence": (
                f"held-out NRMSE {before.nrmse_test:.4f} -> {after.nrmse_test:.4f}, training dBIC {d_bic:.0f}, "
                f"held-out log-likelihood gain {ho_gain:.0f} (BIC-penalised); located: {where}"
            ),
            "mjcf": effect.mjcf,
        }
        if hasattr(effect, "driver"):
            entry["variant"] = effect.driver
        if effect.name == "latency" and entry["params"]["delay"] < -TIMING_OFFSET_SAMPLES * dt:
            entry.update(_timing_offset(entry["params"]["delay"], dt))
        (findings if verdict == "explained" else partial).append(entry)
    return findings, partial
