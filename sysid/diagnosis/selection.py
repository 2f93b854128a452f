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

from sysid.diagnosis.residuals import Residuals, locate, residuals
from sysid.diagnosis.scoring import Candidate, candidate_model, run_candidates, score_candidate, time_split
from sysid.diagnosis.starts import equation_error_data, presliding_evidence, starting_points
from sysid.diagnosis.testability import coverage, testability
from sysid.diagnosis.thresholds import (
    BIC_MARGIN,
    CANDIDATE_TOL,
    EXPLAINED_EXCESS,
    MAX_EFFECTS,
    MIN_RELATIVE_GAIN,
    STRUCTURED_EXCESS,
    TWO_PI,
)
from sysid.errors import FitError
from sysid.fit.metrics import whiteness
from sysid.fit.problem import OutputErrorProblem, equation_error_guess, noise_level
from sysid.recording.base import Recording
from tribology import (
    EFFECT_NAMES,
    CoulombViscous,
    Effect,
    effect_by_name,
)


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
    start = (
        dict(initial)
        if initial
        else equation_error_guess([r.slice(0, s[2]) for r, s in zip(recordings, split.train)], CoulombViscous())
    )
    baseline = score_candidate([], [start], split)
    base_vals = {k: baseline.values[k] for k in ("J", "Dc", "Dv")}
    say(f"baseline coulomb_viscous: held-out NRMSE {baseline.nrmse_test:.4f}")
    res0 = residuals(CoulombViscous(), base_vals, split.full)
    ee = equation_error_data([r.slice(a, b) for r, a, b in split.train], sigma)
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
            not_tested.append(
                {
                    "effect": effect.name,
                    "reason": why,
                    **({"variant": effect.driver} if hasattr(effect, "driver") else {}),
                }
            )
            continue
        starts = starting_points(effect, base_vals, ee)
        if effect.name == "lugre":
            tstat, sigma0 = presliding_evidence(res0, sigma, dt, base_vals["Dc"])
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
            d0 = starts[0]["delay"] if starts else 0.0
            effect = type(effect)(max(0.0, d0 - 0.004), d0 + 0.004)
            starts = [
                {**st, "delay": min(max(st["delay"] + dd, effect.min_delay), effect.max_delay)}
                for st in starts[:1] + [{**base_vals, "delay": d0}]
                for dd in (-0.001, 0.0, 0.001)
            ]
        # one fit from the best screened start where the equation-error scan already pins the
        # nonlinear parameter (harmonic, knot profile); two elsewhere
        single = effect.name in ("position_dependent_friction", "cogging")
        jobs.append((effect, starts, 1 if single else 2, 40 if single else 100, snr))

    def record(cand: Candidate, snr: float) -> None:
        effect = cand.effects[0]
        accepted, d_bic, ho_gain = _accept(cand, baseline)
        say(
            f"  {cand.name:<30} held-out NRMSE {cand.nrmse_test:.4f}  dBIC {d_bic:9.1f}  held-out gain {ho_gain:9.1f}"
            f"{'  accepted' if accepted else ''}  ({cand.fit_time_s:.1f} s, {cand.iterations} it)"
        )
        fitted.append(cand)
        by_name[effect.name] = cand
        tested.append(
            {
                "effect": effect.name,
                "accepted": accepted,
                "heldout_nrmse": cand.nrmse_test,
                "delta_bic": d_bic,
                "heldout_gain": ho_gain,
                "snr_typical": snr,
                **({"variant": effect.driver} if hasattr(effect, "driver") else {}),
            }
        )
        cand.accepted = accepted  # type: ignore[attr-defined]

    for cand, job in zip(run_candidates(jobs, split, workers), jobs):
        record(cand, job[4])
    if lugre_job is not None:  # started from the Stribeck fit, so it runs after the others
        effect, starts, sigma0, snr = lugre_job
        if "stribeck" in by_name:
            sv = by_name["stribeck"].values
            starts = [
                {**sv, "Fs": sv["Ds"], "vs": sv["ws"], "sigma0": s0} for s0 in (sigma0, 0.5 * sigma0, 2 * sigma0)
            ] + starts
        record(score_candidate([effect], starts, split, n_fit=1, max_iter=30, tol=CANDIDATE_TOL), snr)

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
            if cand.effects[0].name in names or any(
                set(cand.effects[0].replaces) & set(e.replaces) for e in current.effects
            ):
                continue
            effs = list(current.effects) + list(cand.effects)
            start = {**current.values, **{k: v for k, v in cand.values.items() if k not in current.values}}
            combo = score_candidate(effs, [start], split, n_fit=1, tol=CANDIDATE_TOL)
        ok, _, _ = _accept(combo, current)
        if ok:
            steps.append((current, combo))
            chosen.append(cand)
            current = combo
    final = current
    final_model = candidate_model(final.effects)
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
            "evidence": (
                f"held-out NRMSE {before.nrmse_test:.4f} -> {after.nrmse_test:.4f}, training dBIC {d_bic:.0f}, "
                f"held-out log-likelihood gain {ho_gain:.0f} (BIC-penalised); located: {where}"
            ),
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
