"""High-level fit of recordings grouped by motor: validation, breakaway, fit, report, plots."""

from __future__ import annotations

from collections.abc import Callable, Sequence
from pathlib import Path

from sysid.fit.breakaway import detect_breakaway
from sysid.fit.electrical import breakaway_torque, electrical_line, electrical_setup, electrical_summary
from sysid.fit.problem import MIN_FIT_SAMPLES, FitResult, fit_recordings
from sysid.fit.report import build_report, format_table
from sysid.fit.servo import fit_servo_recordings, is_servo, servo_breakaway, servo_summary, servo_table
from sysid.recording.base import Recording
from sysid.recording.load import load_recordings
from sysid.recording.sanity import fit_warnings, validate_all
from tribology import CoulombViscous
from tribology.errors import FitError


def group_by_motor(recordings: Sequence[Recording]) -> dict[str, list[Recording]]:
    groups: dict[str, list[Recording]] = {}
    for rec in recordings:
        groups.setdefault(rec.motor, []).append(rec)
    return groups


def fit_motor_recordings(
    recordings: Sequence[Recording],
    motor: str | None = None,
    holdout_fraction: float = 0.3,
    warn: Callable[[str], None] | None = None,
    holdout_by: str | None = None,
    holdout_value: str | None = None,
    effects: Sequence[str] = (),
) -> tuple[dict[str, tuple[FitResult, dict]], dict]:
    """Validate and fit every motor (or only ``motor``); returns results and the JSON report.

    Servo recordings (``input: servo``) get the closed-loop fit (:mod:`sysid.fit.servo`) with the
    candidate ``effects`` and, with ``holdout_by`` (``kp`` or ``trajectory``), the recordings at one
    condition (``holdout_value``, default the last in sorted order) held out; other recordings refuse
    ``holdout_by`` and ``effects`` in one line.

    Every warning (partial recording, saturated samples, time gaps, jitter, implausible fitted
    values) goes to ``warn`` as it arises and into the report's ``warnings`` list.
    """
    warnings: list[str] = []

    def note(message: str) -> None:
        warnings.append(message)
        if warn:
            warn(message)

    groups = group_by_motor(recordings)
    if motor is not None:
        if motor not in groups:
            raise FitError(f"no recording of motor {motor!r} (found {', '.join(groups)})")
        groups = {motor: groups[motor]}
    for recs in groups.values():  # only the motors fitted: another motor's short log is no reason to refuse
        validate_all(recs, note, MIN_FIT_SAMPLES)
    servo_groups = {m: is_servo(recs) for m, recs in groups.items()}
    if not all(servo_groups.values()) and (holdout_by or effects):
        option = "--holdout-by" if holdout_by else "--effects"
        raise FitError(f"{option} applies to servo recordings (input: servo); use --holdout FRACTION for the others")
    results, electrical, servo = {}, {}, {}
    for m, recs in groups.items():
        if servo_groups[m]:
            result, setup = fit_servo_recordings(recs, effects, holdout_fraction, holdout_by, holdout_value, note=note)
            results[m] = (result, servo_breakaway(result, effects))
            servo[m] = servo_summary(result, setup, recs)
            electrical[m] = servo[m]["electrical"]
            for message in fit_warnings(result.values(), recs[0].motor_model, m):
                note(message)
            continue
        setup = electrical_setup(recs, m)  # voltage/duty commands: a DC motor with two of kt, R, J known
        breakaway = detect_breakaway(recs)
        if setup is None:
            result = fit_recordings(recs, CoulombViscous(), holdout_fraction=holdout_fraction)
        else:
            result = fit_recordings(
                recs,
                setup.model,
                holdout_fraction=holdout_fraction,
                initial=setup.initial,
                free=setup.free,
                fixed=setup.fixed,
            )
            breakaway = breakaway_torque(breakaway, result.params["kt"].value, result.params["R"].value)
            electrical[m] = electrical_summary(result, setup)
        for message in fit_warnings({k: p.value for k, p in result.params.items()}, recs[0].motor_model, m):
            note(message)
        results[m] = (result, breakaway)
    models = sorted({r.model for r, _ in results.values()})
    options = {"model": models[0] if len(models) == 1 else models, "holdout_fraction": holdout_fraction, "motor": motor}
    if servo:
        options.update({"holdout_by": holdout_by, "holdout_value": holdout_value, "effects": list(effects)})
    used = [r for recs in groups.values() for r in recs]
    report = build_report(results, used, options)
    for m, summary in electrical.items():  # the electrical model of DC-motor fits (read by model_gen and the table)
        report["motors"][m]["electrical"] = summary
        if m == report["motor"]:
            report["electrical"] = summary
    for m, summary in servo.items():  # the closed loop of servo fits
        report["motors"][m]["servo"] = summary
        if m == report["motor"]:
            report["servo"] = summary
    report["warnings"] = warnings
    return results, report


def fit_files(
    paths: Sequence[str | Path],
    motor: str | None = None,
    holdout_fraction: float = 0.3,
    warn: Callable[[str], None] | None = None,
    holdout_by: str | None = None,
    holdout_value: str | None = None,
    effects: Sequence[str] = (),
) -> tuple[dict[str, tuple[FitResult, dict]], dict]:
    """Load recordings from files and fit them (see :func:`fit_motor_recordings`)."""
    return fit_motor_recordings(
        load_recordings(list(paths)), motor, holdout_fraction, warn, holdout_by, holdout_value, effects
    )


def tables(results: dict[str, tuple[FitResult, dict]], report: dict | None = None) -> str:
    """The result tables; with the ``report``, DC-motor fits get a line stating their electrical model."""
    blocks = (report or {}).get("motors", {})
    return "\n\n".join(
        (servo_table(m, r) if r.metrics.get("output") == "q" else format_table(m, r, b))
        + ("\n" + electrical_line(blocks[m]["electrical"]) if "electrical" in blocks.get(m, {}) else "")
        for m, (r, b) in results.items()
    )
