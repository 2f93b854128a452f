"""Diagnosis of position-controlled servo logs (``input: servo``): which friction law the data supports.

Built on the closed-loop servo fit (:mod:`sysid.fit.servo`). Pipeline (:func:`diagnose_servo`):

1. Hold-out by condition: every recording at one firmware gain when the logs have two or more kp
   values (the lowest by default: the softest loop, where friction shows most; the stiffest loop
   hides it behind the position error it corrects), else every recording of one goal trajectory,
   else the last ``holdout_fraction`` (30 %) of each recording.
2. What the logs can test (``not_tested`` otherwise, with the excitation that would make it
   testable): ``stribeck`` needs reversals under torque (passages through low speed);
   ``load_dependent_friction`` and ``backdrive_asymmetry`` need a load the motor holds and that
   back-drives it (a pendulum's gravity: samples where the firmware's voltage opposes the motion);
   ``latency`` (a delay between the firmware's voltage and the torque) and ``deadzone`` (a dead band
   on the drive torque) need motion under torque; ``coulomb_asymmetry`` needs motion both ways;
   ``lugre`` (bristle pre-sliding) needs reversals as ``stribeck`` does; ``friction_drift`` (Dc
   changing with the time from a run's start) needs motion spread over 2 s of a run; ``cogging``
   (a torque periodic in the output angle, its harmonic from the equation error and held) needs
   two cycles within the swing; ``position_dependent_friction`` (Dc over 12 angle knots, those the
   swing does not reach held at 0, as is the most visited one) needs four knots reached.
3. Baseline (Coulomb + viscous + DC motor) and each testable candidate are fitted on the training
   part alone and scored on the held-out part (mean absolute angle error, mrad).
4. A candidate is accepted only if it (a) cuts the held-out MAE by at least
   :data:`MIN_HELDOUT_GAIN` and by more than :data:`FLOOR_MARGIN` of the measurement floor, and
   (b) lowers the training BIC by :data:`BIC_MARGIN`, with the sample count reduced to the
   residual's effective number of independent samples; the best accepted single effect is the
   first finding (other accepted effects within :data:`FLOOR_MARGIN` of the floor of its held-out
   MAE are listed as ``indistinguishable_from``: the logs do not tell them apart). A pair with it is
   tried only while the held-out MAE stays above :data:`EXPLAINED_FLOOR` times the floor (a
   structured residual), under the same rule.
5. Verdict: ``no_missing_physics`` when the baseline already predicts to the floor and nothing is
   accepted, ``explained`` when the findings bring the held-out MAE to the floor, ``unexplained``
   otherwise (accepted effects then listed as ``partial``). Findings are refitted on all the data
   for their values and 95 % intervals (:func:`sysid.fit.servo.fit_servo_recordings`).
6. Warnings (the report's ``warnings``, each also given to ``note``): the units sanity layer's, a fitted
   motor implausible for its family (:func:`sysid.fit.servo.family_warnings`, on the baseline's training
   fit and each finding's all-data fit) and the ``notes`` on what the logs lack.

The floor is the position measurement's own error: the encoder quantisation (step/4 mean absolute
error for a uniform rounding error) or the high-frequency scatter of the measured angle (about a
7-sample quadratic smoother, on slow samples only: on fast ones the host's sample-time jitter
would count as scatter), whichever is larger.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np
from scipy.signal import savgol_filter

from sysid.diagnosis.thresholds import BIC_MARGIN
from sysid.fit.servo import (
    COGGING_HARMONICS,
    KNOT_MIN_SAMPLES,
    SERVO_EFFECTS,
    HeldoutFit,
    cogging_harmonics,
    family_warnings,
    fit_servo_recordings,
    is_servo,
    knot_samples,
    moving_speed,
    servo_heldout_fit,
    training_recordings,
)
from sysid.fit.servo_sim import ServoRun, servo_run
from sysid.recording.base import Recording
from sysid.recording.sanity import validate_all
from tribology import PositionDependentFriction, effect_by_name
from tribology.errors import FitError
from tribology.servo import servo_family

SCHEMA = "ballbot-sysid/servo-diagnosis/1"
MIN_HELDOUT_GAIN = 0.15  # an accepted effect cuts the held-out MAE by at least 15 % ...
FLOOR_MARGIN = 0.25  # ... and by more than a quarter of the measurement floor [fraction of the floor]
EXPLAINED_FLOOR = 1.5  # held-out MAE within 1.5x the floor: nothing structured left to explain
TIME_HOLDOUT = 0.3  # fraction of each recording held out when all logs share one kp and one trajectory
SCREEN_EVALUATIONS = 20  # solver evaluations per candidate's training fit (a true effect converges in 5-15)
SLOW_SPEED = 0.5  # rad/s, the angle's scatter is measured below this speed (sample-time jitter stays small)
MOVING_SPEED = 0.05  # rad/s, a sample counts as moving above this speed
MIN_REVERSALS = 4  # reversals under torque the stribeck test needs
MIN_BACKDRIVEN = 50  # samples with the voltage opposing the motion the load tests need
MIN_MOVING_UNDER_TORQUE = 100  # moving samples with torque enabled the command-path, drift and cogging tests need
MIN_DRIFT_SPAN = 2.0  # s, time between a recording's first and last moving sample the friction drift test needs
MIN_KNOTS = 4  # position-dependent friction knots reached the test needs (one is the profile's held reference)
UNITS = {"kt": "N m/A", "R": "ohm", "J": "kg m^2", "Dc": "N m", "Dv": "N m s/rad"}


def holdout_choice(runs: Sequence[ServoRun], by: str | None, value: str | None) -> tuple[str | None, str | None]:
    """(holdout_by, holdout_value): the given ones, else by kp (two or more gains; the lowest held out), else by
    trajectory, else time (None, None)."""
    if value is not None and by is None:
        raise FitError("--holdout-value needs --holdout-by")
    if by == "kp" and value is None and len({r.kp for r in runs}) > 1:
        return by, f"{min(r.kp for r in runs):g}"
    if by is not None:
        return by, value
    if len({r.kp for r in runs}) > 1:
        return "kp", f"{min(r.kp for r in runs):g}"
    if len({r.trajectory for r in runs}) > 1 and all(r.trajectory for r in runs):
        return "trajectory", None
    return None, None


def measurement_floor(recordings: Sequence[Recording]) -> dict:
    """The position measurement's error floor [mrad]: encoder quantisation or the angle's scatter on slow samples."""
    counts = servo_family(recordings[0].meta["servo"]["family"]).counts_per_rev
    quant = 1000.0 * 2.0 * math.pi / counts / 4.0
    scatter = []
    for r in recordings:
        if r.n >= 15:
            q = np.asarray(r.q, float)
            slow = np.abs(np.asarray(r.qd, float)) < SLOW_SPEED
            scatter.append(np.abs(q - savgol_filter(q, 7, 2))[slow])
    pooled = np.concatenate(scatter) if scatter else np.zeros(0)
    hf = 1000.0 * float(np.mean(pooled)) if pooled.size else 0.0
    return {"mae_mrad": max(quant, hf), "quantisation_mrad": quant, "scatter_mrad": hf}


def coverage(
    recordings: Sequence[Recording], runs: Sequence[ServoRun], train: Sequence[Recording] | None = None
) -> dict:
    """Facts about the excitation: moving samples, reversals under torque, back-driven samples, free fall, gravity;
    the cogging harmonics and friction knots the training recordings ``train`` (default: all) reach."""
    moving = reversals = backdriven = driving = free = under_torque = forward = back = 0
    span_s, span_rad = 0.0, 0.0
    reach = list(train) if train is not None else list(recordings)  # what a held-out fit can learn from
    harmonics = cogging_harmonics(reach)
    for rec in recordings:
        qd = moving_speed(rec)
        on = np.asarray(rec.torque_enable) > 0.5
        mv = np.abs(qd) > MOVING_SPEED
        volts = np.asarray(rec.tau_cmd, float)
        big = np.abs(volts) > 0.05 * max(float(np.max(np.abs(volts))), 1e-9)
        moving += int(np.sum(mv))
        s = np.sign(qd[mv & on])
        reversals += int(np.sum(s[1:] != s[:-1]))
        backdriven += int(np.sum(mv & on & big & (volts * qd < 0)))
        driving += int(np.sum(mv & on & big & (volts * qd > 0)))
        free += int(np.sum(mv & ~on))
        under_torque += int(np.sum(mv & on))
        forward += int(np.sum(mv & (qd > 0)))
        back += int(np.sum(mv & (qd < 0)))
        if np.any(mv):
            span_s = max(span_s, float(np.ptp(rec.t[mv])))
            span_rad = max(span_rad, float(np.ptp(np.asarray(rec.q, float)[mv])))
    return {
        "moving_samples": moving,
        "reversals_under_torque": reversals,
        "backdriven_samples": backdriven,
        "driving_samples": driving,
        "free_motion_samples": free,
        "moving_under_torque_samples": under_torque,
        "moving_pos_samples": forward,
        "moving_neg_samples": back,
        "moving_span_s": span_s,
        "moving_angle_span_rad": span_rad,
        "cogging_harmonics": [harmonics[0], harmonics[-1]] if harmonics else [],
        "friction_knots_reached": int(np.sum(knot_samples(PositionDependentFriction(), reach) >= KNOT_MIN_SAMPLES)),
        "gravity_load": any(r.gravity_moment > 0 for r in runs),
        "kp_values": sorted({r.kp for r in runs}),
        "trajectories": sorted({r.trajectory for r in runs if r.trajectory}),
    }


REGIMES = {"torque-off (free swing)": False, "moving under torque": True}  # regime -> torque enabled


def time_holdout_gap(recordings: Sequence[Recording], fraction: float) -> str:
    """Why the time hold-out (the last ``fraction`` of each recording) cannot test a model, or "": a regime (the
    torque-off free swing, motion under torque) the held-out tails hold in :data:`MIN_MOVING_UNDER_TORQUE`
    samples or more while the training heads hold fewer than that or than the tails, so the score would
    measure an extrapolation of motion the fit saw too little of, not missing physics. The message says how
    long the recordings must be (with the regime lasting from its first sample to the end of the run)."""
    for regime, on in REGIMES.items():
        train = test = 0
        needed = 0.0  # s, the recording length at which every head would hold enough of the regime
        for rec in recordings:
            t = np.asarray(rec.t, float) - float(rec.t[0])
            inside = (np.abs(moving_speed(rec)) > MOVING_SPEED) & ((np.asarray(rec.torque_enable) > 0.5) == on)
            head = t < (1.0 - fraction) * t[-1]
            train += int(np.sum(inside & head))
            test += int(np.sum(inside & ~head))
            if np.any(inside):
                start, dt = float(t[np.argmax(inside)]), float(np.median(np.diff(t)))
                needed = max(
                    needed, start / (1.0 - 2.0 * fraction), (start + MIN_MOVING_UNDER_TORQUE * dt) / (1.0 - fraction)
                )
        if test >= MIN_MOVING_UNDER_TORQUE and train < max(test, MIN_MOVING_UNDER_TORQUE):
            how = (
                f"record at least {math.ceil(10.0 * needed) / 10.0:.1f} s per run, or logs"
                if fraction < 0.5
                else "logs"
            )
            return (
                f"the time hold-out (the last {fraction:.0%} of each recording) holds {test} {regime} samples but the "
                f"first {1.0 - fraction:.0%} only {train} (need as many, and {MIN_MOVING_UNDER_TORQUE} or more): the "
                f"fit would be scored on an extrapolation of motion it saw too little of; {how} at two or more kp "
                "or trajectories to hold out by condition (--holdout-by)"
            )
    return ""


def untestable_reason(effect: str, cov: dict) -> str:
    """Why the logs cannot test ``effect`` and what excitation would (empty when they can)."""
    if effect in ("stribeck", "lugre") and cov["reversals_under_torque"] < MIN_REVERSALS:
        return (
            f"the servo reverses only {cov['reversals_under_torque']} time(s) under torque: no passages through low "
            "speed to see friction fall from breakaway (or the bristles' pre-sliding at rest); record a goal that "
            "reverses (sin_sin, up_and_down)"
        )
    moving_effects = ("latency", "deadzone", "friction_drift", "cogging")
    if effect in moving_effects and cov["moving_under_torque_samples"] < MIN_MOVING_UNDER_TORQUE:
        return (
            f"the servo moves under torque in only {cov['moving_under_torque_samples']} sample(s) (need "
            f"{MIN_MOVING_UNDER_TORQUE}): the firmware's command path and the friction's course show only while it "
            "drives a motion; record a goal that moves (sin_sin, up_and_down, lift_and_drop)"
        )
    if effect == "friction_drift" and cov["moving_span_s"] < MIN_DRIFT_SPAN:
        return (
            f"the servo moves over only {cov['moving_span_s']:.1f} s of a recording (need {MIN_DRIFT_SPAN:g} s): a "
            "drift of friction with time needs motion early and late in a run; record longer runs"
        )
    if effect == "cogging" and not cov["cogging_harmonics"]:
        return (
            f"the servo moves over {cov['moving_angle_span_rad']:.2f} rad only: an angle-periodic torque needs two "
            f"cycles within the span (up to {COGGING_HARMONICS[-1]} per revolution); record a goal with a wider swing"
        )
    if effect == "position_dependent_friction" and cov["friction_knots_reached"] < MIN_KNOTS:
        return (
            f"the servo moves past {cov['friction_knots_reached']} friction knot(s) of "
            f"{PositionDependentFriction().knots} (need {MIN_KNOTS}, {KNOT_MIN_SAMPLES} moving samples within reach "
            "of each): friction that varies with the angle needs a swing over several knots; record a wider swing"
        )
    if effect == "coulomb_asymmetry" and min(cov["moving_pos_samples"], cov["moving_neg_samples"]) < MIN_BACKDRIVEN:
        return (
            f"the servo moves {cov['moving_pos_samples']} sample(s) forward and {cov['moving_neg_samples']} back "
            f"(need {MIN_BACKDRIVEN} each way): friction per direction needs motion both ways; record a goal that "
            "reverses (sin_sin, up_and_down)"
        )
    if effect in ("load_dependent_friction", "backdrive_asymmetry"):
        if not cov["gravity_load"]:
            return (
                "no load: a free wheel (no gravity) is never held against a load nor back-driven by one; record on a "
                "pendulum arm (rig kind pendulum with its mass and length)"
            )
        if cov["backdriven_samples"] < MIN_BACKDRIVEN or cov["driving_samples"] < MIN_BACKDRIVEN:
            return (
                f"the load back-drives the motor in {cov['backdriven_samples']} sample(s) and the motor drives it in "
                f"{cov['driving_samples']} (need {MIN_BACKDRIVEN} of each): lower the arm under torque and lift it "
                "again, for longer or at more gains (up_and_down, sin_sin: BAM's 6 s runs)"
            )
    return ""


def effective_samples(residual: np.ndarray) -> float:
    """Independent samples in a residual: n over the integrated autocorrelation time (summed to its first zero)."""
    r = np.asarray(residual, float) - float(np.mean(residual))
    n = r.size
    if n < 4 or not np.any(r):
        return float(max(n, 1))
    f = np.fft.rfft(r, 2 * n)
    acf = np.fft.irfft(f * np.conj(f))[:n]
    acf = acf / acf[0]
    stop = int(np.argmax(acf <= 0.0)) if np.any(acf <= 0.0) else n
    tau = max(1.0, 1.0 + 2.0 * float(np.sum(acf[1:stop])))
    return max(n / tau, 2.0)


def bic(fit: HeldoutFit, n_eff: float) -> float:
    """BIC of a training fit with ``n_eff`` independent samples: n_eff*log(RSS/n) + k*log(n_eff)."""
    r = fit.train_residual
    return n_eff * math.log(max(float(r @ r) / r.size, 1e-300)) + fit.n_free * math.log(n_eff)


@dataclass
class _Scored:
    fit: HeldoutFit
    bic: float
    refined: bool = False  # its training fit ran past the screen's evaluation cap

    @property
    def mae(self) -> float:
        return float(self.fit.heldout["mae_mrad"])

    @property
    def name(self) -> str:
        return "+".join(self.fit.effects)


def _heldout_failure(cand: _Scored, ref: _Scored, floor: float) -> str:
    """Why ``cand`` fails the held-out rules against ``ref`` (the gain and the floor margin), or ""."""
    drop = ref.mae - cand.mae
    gain = drop / ref.mae if ref.mae > 0 else 0.0
    if gain < MIN_HELDOUT_GAIN:
        return f"held-out MAE {ref.mae:.3f} -> {cand.mae:.3f} mrad ({-100 * gain:+.1f} %, needs -15 %)"
    if drop <= FLOOR_MARGIN * floor:
        return f"held-out MAE drops {drop:.3f} mrad, within {FLOOR_MARGIN:g} x the floor {floor:.3f} mrad"
    return ""


def _compare(cand: _Scored, ref: _Scored, floor: float) -> tuple[bool, str]:
    """(accepted, why) for ``cand`` against ``ref``: the held-out and BIC rules of the module docstring."""
    failure = _heldout_failure(cand, ref, floor)
    if failure:
        return False, failure
    d_bic = cand.bic - ref.bic
    if d_bic > -BIC_MARGIN:
        return False, f"training BIC {d_bic:+.1f} (needs < -{BIC_MARGIN:g})"
    return True, f"held-out MAE {100 * (cand.mae - ref.mae) / ref.mae:+.1f} %, training BIC {d_bic:+.1f}"


def _conflict(a: str, b: str) -> bool:
    """True when effects ``a`` and ``b`` cannot be composed (LuGre has its own friction law)."""
    return b in effect_by_name(a).conflicts or a in effect_by_name(b).conflicts


def _candidate_row(s: _Scored, base: _Scored, accepted: bool, why: str) -> dict:
    return {
        "effect": s.name,
        "params": {k: v for k, v in s.fit.heldout["train_params"].items()},
        "heldout_mae_mrad": s.mae,
        "baseline_heldout_mae_mrad": base.mae,
        "relative_change": (s.mae - base.mae) / base.mae if base.mae > 0 else 0.0,
        "delta_bic": s.bic - base.bic,
        "accepted": accepted,
        "reason": why,
    }


def _finding(
    effects: tuple[str, ...],
    recordings: Sequence[Recording],
    before: _Scored,
    after: _Scored,
    why: str,
) -> dict:
    """A finding: the effect's values and 95 % intervals from the all-data fit, the held-out evidence."""
    result, _ = fit_servo_recordings(  # held out: the screen's; started from its training-part values too
        recordings, effects=effects, holdout_fraction=0.0, warm=after.fit.heldout["train_params"]
    )
    effect = effect_by_name(effects[-1])
    names = [p.name for p in effect.parameters]
    return {
        "effect": effects[-1],
        "params": {n: result.params[n].value for n in names},
        "ci95": {n: list(result.params[n].ci95) for n in names},
        "units": {p.name: p.units for p in effect.parameters},
        "heldout_mae_mrad_before": before.mae,
        "heldout_mae_mrad_after": after.mae,
        "evidence": {
            "rule": why,
            "delta_bic": after.bic - before.bic,
            "model": "coulomb_viscous+dc_motor+" + "+".join(effects),
            "all_params": result.values(),
            "all_data_mae_mrad": result.metrics["mae_mrad"],
        },
        "held": {
            n: v for n, v in result.solver.get("held", {}).items() if n in names
        },  # held, not fitted (ci95 [v, v])
        "mjcf": effect.mjcf,
        "native": not effect.mjcf.startswith("no native"),
    }


@dataclass
class _Screen:
    """What every candidate is screened against: the recordings, their hold-out, the baseline, the floor."""

    recordings: list[Recording]
    holdout: dict  # the hold-out keywords of :func:`servo_heldout_fit` (fraction, by, value)
    n_eff: float  # independent samples of the baseline's training residual (:func:`effective_samples`)
    floor: dict  # the measurement floor (:func:`measurement_floor`) [mrad]
    base: _Scored  # the baseline, Coulomb + viscous + DC motor

    @property
    def floor_mae(self) -> float:
        """The measurement floor's mean absolute error [mrad]."""
        return float(self.floor["mae_mrad"])

    def score(self, effects: tuple[str, ...], start: _Scored) -> _Scored:
        """``effects`` fitted on the training part (at most SCREEN_EVALUATIONS solver evaluations) from
        ``start``'s training values, the last effect at its null value, and scored."""
        values = dict(start.fit.heldout["train_params"])
        warm = {**values, **effect_by_name(effects[-1]).null(values)}
        fit = servo_heldout_fit(self.recordings, effects, **self.holdout, warm=warm, max_nfev=SCREEN_EVALUATIONS)
        return _Scored(fit, bic(fit, self.n_eff))


def _refine(sc: _Screen, best: _Scored, why: str) -> tuple[_Scored, str]:
    """A candidate's training fit continued past the screen's evaluation cap (a large delay or a strong law
    converges in more); kept (``refined``) when it fits the training part better and passes every rule."""
    warm = dict(best.fit.heldout["train_params"])
    fit = servo_heldout_fit(sc.recordings, best.fit.effects, **sc.holdout, warm=warm)
    if float(fit.train_residual @ fit.train_residual) >= float(best.fit.train_residual @ best.fit.train_residual):
        return best, why
    refined = _Scored(fit, bic(fit, sc.n_eff), refined=True)
    ok, refined_why = _compare(refined, sc.base, sc.floor_mae)
    return (refined, refined_why) if ok else (best, why)


def diagnose_servo(
    recordings: Sequence[Recording],
    holdout_by: str | None = None,
    holdout_value: str | None = None,
    effects: Sequence[str] = SERVO_EFFECTS,
    note: Callable[[str], None] | None = None,
    holdout_fraction: float = TIME_HOLDOUT,
) -> dict:
    """Diagnose one servo's recordings; the report (module docstring). FitError (one line) for bad input."""
    t0 = time.perf_counter()
    warnings: list[str] = []  # every line given to ``note``, kept for the report

    def warn(message: str) -> None:
        warnings.append(message)
        if note:
            note(message)

    recordings = _checked(recordings, effects, warn)
    runs = [servo_run(r) for r in recordings]
    by, value = holdout_choice(runs, holdout_by, holdout_value)
    kw = {"holdout_fraction": holdout_fraction, "holdout_by": by, "holdout_value": value}
    gap = time_holdout_gap(recordings, holdout_fraction) if by is None else ""
    if gap:
        raise FitError(gap)
    floor = measurement_floor(recordings)
    cov = coverage(recordings, runs, training_recordings(recordings, runs, holdout_fraction, by, value))

    base_fit = servo_heldout_fit(recordings, (), **kw)
    supply = max(float(np.median(r.supply)) for r in runs)
    family = recordings[0].meta["servo"]["family"]
    for message in family_warnings(base_fit.heldout["train_params"], family, supply, "servo diagnosis baseline"):
        warn(message)
    n_eff = effective_samples(base_fit.train_residual)
    sc = _Screen(recordings, kw, n_eff, floor, _Scored(base_fit, bic(base_fit, n_eff)))
    not_tested, testable = [], []
    for name in effects:
        why = untestable_reason(name, cov)
        if why:
            not_tested.append({"effect": name, "reason": why})
        else:
            testable.append(name)

    rows, accepted = _screen_singles(sc, testable)
    chosen, final, rows, close = _choose(sc, testable, rows, accepted)
    limit = EXPLAINED_FLOOR * sc.floor_mae
    if not chosen:
        verdict = "no_missing_physics" if sc.base.mae <= limit else "unexplained"
    else:
        verdict = "explained" if final.mae <= limit else "unexplained"
    entries = [_finding(effs, recordings, before, after, why) for effs, before, after, why in chosen]
    for entry in entries:  # the all-data refit of each finding, checked as the baseline was
        who = f"servo diagnosis {entry['evidence']['model']}"
        for message in family_warnings(entry["evidence"]["all_params"], family, supply, who):
            warn(message)
    if entries:
        entries[0]["evidence"]["indistinguishable_from"] = close
    notes = _notes(cov)
    for message in notes:
        warn(message)
    report = _report(sc, cov, verdict, final, entries, rows, not_tested, notes)
    report["warnings"] = warnings
    report["time_s"] = time.perf_counter() - t0
    return report


def _checked(
    recordings: Sequence[Recording], effects: Sequence[str], note: Callable[[str], None] | None = None
) -> list[Recording]:
    """The recordings as a list, through the units sanity layer ``ballbot fit`` applies
    (:func:`sysid.recording.sanity.validate_all`, warnings to ``note``); FitError when there are none, they are
    not servo logs or an effect is not a servo candidate, RecordingError for data in the wrong units."""
    recordings = list(recordings)
    if not recordings:
        raise FitError("no servo recordings to diagnose")
    if not is_servo(recordings):
        raise FitError("the servo diagnosis needs servo recordings (metadata input: servo)")
    for name in effects:
        if name not in SERVO_EFFECTS:
            raise FitError(f"effect {name!r} is not a servo candidate; choose from {', '.join(SERVO_EFFECTS)}")
    validate_all(recordings, note)
    return recordings


def _screen_singles(sc: _Screen, testable: Sequence[str]) -> tuple[list[dict], list[tuple[_Scored, str]]]:
    """Each testable effect alone against the baseline: (candidate rows, the accepted ones with their rule)."""
    rows, accepted = [], []
    for name in testable:
        s = sc.score((name,), sc.base)
        ok, why = _compare(s, sc.base, sc.floor_mae)
        # it passes the held-out rules but not the BIC one: the evaluation cap may have stopped its fit short
        if not ok and not _heldout_failure(s, sc.base, sc.floor_mae):
            s, why = _refine(sc, s, why)
            ok = s.refined
        rows.append(_candidate_row(s, sc.base, ok, why))
        if ok:
            accepted.append((s, why))
    return rows, accepted


def _choose(
    sc: _Screen, testable: Sequence[str], rows: list[dict], accepted: list[tuple[_Scored, str]]
) -> tuple[list[tuple[tuple[str, ...], _Scored, _Scored, str]], _Scored, list[dict], list[str]]:
    """The best accepted single effect (refined), then the best accepted pair with it while a structured
    residual is left: (chosen steps as (effects, before, after, rule), the final model, the candidate rows,
    the accepted effects as well supported as the first finding)."""
    if not accepted:
        return [], sc.base, rows, []
    best, why = min(accepted, key=lambda a: a[0].mae)
    close = [s.name for s, _ in accepted if s is not best and s.mae - best.mae <= FLOOR_MARGIN * sc.floor_mae]
    if not best.refined:
        best, why = _refine(sc, best, why)
        rows = [_candidate_row(best, sc.base, True, why) if r["effect"] == best.name else r for r in rows]
    chosen = [((best.fit.effects[0],), sc.base, best, why)]
    final = best
    if final.mae > EXPLAINED_FLOOR * sc.floor_mae:
        pair_rows, top = _best_pair(sc, best, testable)
        rows.extend(pair_rows)
        if top is not None:
            chosen.append((top[0].fit.effects, best, top[0], top[1]))
            final = top[0]
    return chosen, final, rows, close


def _best_pair(sc: _Screen, best: _Scored, testable: Sequence[str]) -> tuple[list[dict], tuple[_Scored, str] | None]:
    """Every composable pair of ``best`` with another testable effect against ``best``: (candidate rows, the
    accepted pair with the lowest held-out MAE and its rule, or None)."""
    rows, pairs = [], []
    first = best.fit.effects[0]
    for name in testable:
        if name == first or _conflict(first, name):
            continue
        s = sc.score((first, name), best)
        ok, why = _compare(s, best, sc.floor_mae)
        rows.append(_candidate_row(s, sc.base, ok, f"against {best.name}: {why}"))
        if ok:
            pairs.append((s, why))
    return rows, (min(pairs, key=lambda a: a[0].mae) if pairs else None)


def _notes(cov: dict) -> list[str]:
    """What the logs lack for a sharper diagnosis (the report's ``notes``)."""
    if cov["free_motion_samples"] == 0:
        return [
            "no torque-off phase (free fall) in the logs: back-EMF kt^2/R and viscous Dv are told apart only weakly; "
            "add a lift_and_drop run"
        ]
    return []


def _report(
    sc: _Screen,
    cov: dict,
    verdict: str,
    final: _Scored,
    entries: list[dict],
    rows: list[dict],
    not_tested: list[dict],
    notes: list[str],
) -> dict:
    """The servo diagnosis report (without its ``time_s``)."""
    ho = sc.base.fit.heldout
    recordings = sc.recordings
    return {
        "schema": SCHEMA,
        "kind": "servo",
        "verdict": verdict,
        "baseline": {
            "model": "coulomb_viscous+dc_motor",
            "params": dict(ho["train_params"]),
            "units": UNITS,
            "heldout_mae_mrad": sc.base.mae,
            "heldout_nrmse": float(ho["nrmse"]),
        },
        "final_model": {
            "model": "+".join(["coulomb_viscous", "dc_motor", *final.fit.effects]),
            "heldout_mae_mrad": final.mae,
            "train_params": dict(final.fit.heldout["train_params"]),
        },
        "findings": entries if verdict == "explained" else [],
        "partial": entries if verdict != "explained" else [],
        "candidates": rows,
        "not_tested": not_tested,
        "holdout": {
            "by": ho["by"],
            **({"value": ho["value"]} if "value" in ho else {"fraction": ho["fraction"]}),
            "recordings": ho["recordings"],
        },
        "floor": sc.floor,
        "rule": {
            "min_heldout_gain": MIN_HELDOUT_GAIN,
            "floor_margin": FLOOR_MARGIN,
            "explained_floor": EXPLAINED_FLOOR,
            "bic_margin": BIC_MARGIN,
            "effective_samples": sc.n_eff,
            "training_samples": int(sc.base.fit.train_residual.size),
        },
        "coverage": cov,
        "notes": notes,
        "servo": {
            "family": servo_family(recordings[0].meta["servo"]["family"]).name,
            "kp": cov["kp_values"],
            "trajectories": cov["trajectories"],
            "rig": recordings[0].meta.get("rig", {"kind": "wheel"}),
        },
    }
