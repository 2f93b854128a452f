"""Fit reports: the JSON artefact (schema ``ballbot-sysid/fit/1``), its reader and the text table."""

from __future__ import annotations

import json
import math
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from sysid.fit.problem import FitResult
from sysid.output import jsonable, write_atomic
from sysid.provenance import provenance, sha256_file
from sysid.recording.base import Recording
from tribology import CoulombViscous
from tribology.errors import ReportError

SCHEMA = "ballbot-sysid/fit/1"
FIT_PARAMS = ("J", "Dc", "Dv")
UNITS = {p.name: p.units for p in CoulombViscous.parameters}


def motor_block(result: FitResult, breakaway: dict) -> dict:
    return {
        "model": result.model,
        "params": {k: p.to_json() for k, p in result.params.items()},
        "breakaway": breakaway,
        "metrics": {**result.metrics, "heldout": result.heldout, "whiteness": result.whiteness},
        "solver": result.solver,
    }


def build_report(results: dict[str, tuple[FitResult, dict]], recordings: Sequence[Recording], options: dict) -> dict:
    """Assemble the JSON report. ``results`` maps motor id -> (FitResult, breakaway)."""
    motors = {m: motor_block(r, b) for m, (r, b) in results.items()}
    first = next(iter(motors))
    inputs, seen = [], {}
    for rec in recordings:
        key = (rec.source, rec.motor)
        if key in seen:  # another piece of a recording split at time holes
            seen[key]["n_samples"] += rec.n
            continue
        inputs.append(
            {
                "path": rec.source,
                "sha256": rec.sha256,
                "motor": rec.motor,
                "n_samples": rec.n,
                "synthetic": bool(rec.meta.get("synthetic", False)),
                **({"truth": rec.meta["truth"]} if "truth" in rec.meta else {}),
            }
        )
        seen[key] = inputs[-1]
    report = {
        "schema": SCHEMA,
        "motor": first,
        **motors[first],
        "motors": motors,
        "provenance": provenance(inputs, options),
    }
    return jsonable(report)


def write_report(report: dict, path: str | Path) -> Path:
    return write_atomic(path, json.dumps(report, indent=2, sort_keys=False) + "\n")


def read_report(path: str | Path) -> dict:
    """Load and check a fit report; ReportError names the first bad field.

    Checks the schema, the top-level ``params.{J,Dc,Dv}`` and every motor block (model name,
    finite values in their units and bounds, breakaway torques); adds ``sha256`` and ``path``.
    """
    path = Path(path)
    if not path.exists():
        raise ReportError(f"{path}: no such fit report")
    if path.is_dir():
        raise ReportError(f"{path}: is a directory, not a fit report")
    try:
        report = json.loads(path.read_text())
    except (json.JSONDecodeError, UnicodeDecodeError) as exc:
        raise ReportError(f"{path}: not valid JSON ({exc})") from None
    return check_report(report, str(path), sha256_file(path))


def check_report(report: Any, where: str, sha256: str) -> dict:
    """Check a fit report already in memory (``where`` names it in errors); adds ``sha256`` and ``path``."""
    if not isinstance(report, dict):
        raise ReportError(f"{where}: fit report must be a JSON object")
    if report.get("schema") != SCHEMA:
        raise ReportError(f"{where}: field 'schema' is {report.get('schema')!r}, expected {SCHEMA!r}")
    params = report.get("params")
    if not isinstance(params, dict):
        raise ReportError(f"{where}: field 'params' is missing or not an object")
    for name in FIT_PARAMS:
        entry = params.get(name)
        if not isinstance(entry, dict) or "value" not in entry:
            raise ReportError(f"{where}: field 'params.{name}.value' is missing")
        value = entry["value"]
        if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
            raise ReportError(f"{where}: field 'params.{name}.value' is not a finite number ({value!r})")
    report = dict(report, sha256=sha256, path=where)
    report_blocks(report)  # every motor block checked now, not when a later stage first reads it
    return report


@dataclass(frozen=True)
class MotorBlock:
    """One motor's identified values in a fit report."""

    motor: str
    model: str
    values: dict[str, float]
    breakaway: dict[str, float | None]  # N m per direction ("pos", "neg"), None if not detected
    recordings: list[dict[str, Any]]  # the report's inputs for this motor (path, sha256, motor)


def report_blocks(report: dict) -> list[MotorBlock]:
    """The checked motor blocks of a report from :func:`read_report` (one block for a one-motor report)."""
    path = str(report.get("path", "fit report"))
    prov = report.get("provenance") if isinstance(report.get("provenance"), dict) else {}
    inputs = prov.get("inputs") if isinstance(prov.get("inputs"), list) else []
    motors = report.get("motors")
    if isinstance(motors, dict) and motors:
        blocks = [(str(mid), f"motors.{mid}.", blk) for mid, blk in motors.items()]
    else:
        blocks = [(str(report.get("motor", "1")), "", report)]
    out = []
    for mid, prefix, blk in blocks:
        model, values, brk = _check_block(path, prefix, blk)
        recs = [
            {"path": i.get("path"), "sha256": i.get("sha256"), "motor": i.get("motor")}
            for i in inputs
            if isinstance(i, dict) and str(i.get("motor", mid)) == mid
        ]
        out.append(MotorBlock(mid, model, values, brk, recs))
    return out


def _check_block(path: str, prefix: str, block: dict) -> tuple[str, dict[str, float], dict[str, float | None]]:
    if not isinstance(block, dict):
        raise ReportError(f"{path}: field '{prefix.rstrip('.') or 'report'}' must be an object")
    model = block.get("model", "coulomb_viscous")
    if not isinstance(model, str) or not model.startswith("coulomb_viscous"):
        raise ReportError(f"{path}: field '{prefix}model' is {model!r}; expected coulomb_viscous[+effects]")
    params = block.get("params")
    if not isinstance(params, dict):
        raise ReportError(f"{path}: field '{prefix}params' is missing or not an object")
    values: dict[str, float] = {}
    for name, entry in params.items():
        f = f"{prefix}params.{name}"
        if not isinstance(entry, dict) or "value" not in entry:
            raise ReportError(f"{path}: field '{f}.value' is missing")
        v = entry["value"]
        if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
            raise ReportError(f"{path}: field '{f}.value' is not a finite number ({v!r})")
        ci = entry.get("ci95")
        if ci is not None and not (
            isinstance(ci, list)
            and len(ci) == 2
            and all(isinstance(c, (int, float)) and not isinstance(c, bool) and math.isfinite(c) for c in ci)
            and ci[0] <= ci[1]
        ):
            raise ReportError(f"{path}: field '{f}.ci95' is not two finite numbers low <= high ({ci!r})")
        units = entry.get("units")
        if name in UNITS and units is not None and units != UNITS[name]:
            raise ReportError(f"{path}: field '{f}.units' is {units!r}, expected {UNITS[name]!r} (unit mistake?)")
        values[name] = float(v)
    for name in UNITS:
        if name not in values:
            raise ReportError(f"{path}: field '{prefix}params.{name}.value' is missing")
        try:
            CoulombViscous.parameter(name).check(values[name])
        except ValueError as exc:
            raise ReportError(f"{path}: field '{prefix}params.{name}.value': {exc}") from None
    brk: dict[str, float | None] = {"pos": None, "neg": None}
    b = block.get("breakaway")
    if isinstance(b, dict):
        for d in ("pos", "neg"):
            tau = (b.get(d) or {}).get("tau") if isinstance(b.get(d), dict) else None
            if tau is not None:
                if not isinstance(tau, (int, float)) or not math.isfinite(tau) or tau < 0:
                    raise ReportError(
                        f"{path}: field '{prefix}breakaway.{d}.tau' is not a non-negative number ({tau!r})"
                    )
                brk[d] = float(tau)
    return model, values, brk


def format_table(motor: str, result: FitResult, breakaway: dict) -> str:
    """Human-readable result table for one motor."""
    lines = [
        f"motor {motor}  model {result.model}  ({result.metrics['n_samples']} samples, "
        f"{result.metrics['n_recordings']} recording(s))"
    ]
    lines.append(f"  {'param':<6}{'value':>12}{'95% CI':>28}  units")
    for name, p in result.params.items():
        lines.append(f"  {name:<6}{p.value:>12.5g}   [{p.ci95[0]:>11.5g}, {p.ci95[1]:>11.5g}]  {p.units}")
    bp, bn = breakaway["pos"].get("tau"), breakaway["neg"].get("tau")
    fmt = lambda x: "n/a" if x is None else f"{x:.4g}"  # noqa: E731
    lines.append(
        f"  breakaway from ramp: +{fmt(bp)} / -{fmt(bn)} N m "
        f"({breakaway['pos']['n_events']}+{breakaway['neg']['n_events']} events)"
    )
    ho = result.heldout
    if "nrmse" in ho:
        lines.append(
            f"  held-out (last {ho['fraction']:.0%}): NRMSE {ho['nrmse']:.4f}  fit {ho['fit_percent']:.2f} %  "
            f"RMSE {ho['rmse']:.4g} rad/s"
        )
    wt = result.whiteness
    lines.append(
        f"  residual: RMSE {result.metrics['rmse']:.4g} rad/s, whiteness Ljung-Box p={wt['ljung_box_p']:.3g} "
        f"({'white' if wt['white'] else 'NOT white: unmodelled dynamics?'})"
    )
    lines.append(
        f"  solver: {result.solver['status']}, {result.solver['iterations']} iterations, "
        f"fit {result.metrics['fit_time_s']:.2f} s"
    )
    return "\n".join(lines)
