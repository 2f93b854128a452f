"""Fit reports: the JSON artefact (schema ``ballbot-sysid/fit/1``), its reader and the text table."""

from __future__ import annotations

import json
import math
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from .errors import ReportError
from .fit import FitResult
from .provenance import provenance, sha256_file
from .recording import Recording

SCHEMA = "ballbot-sysid/fit/1"
FIT_PARAMS = ("J", "Dc", "Dv")


def _jsonable(x: Any) -> Any:
    if isinstance(x, dict):
        return {str(k): _jsonable(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [_jsonable(v) for v in x]
    if hasattr(x, "item"):
        x = x.item()
    if isinstance(x, float) and not math.isfinite(x):
        return None
    return x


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
    inputs, seen = [], set()
    for rec in recordings:
        key = (rec.source, rec.motor)
        if key in seen:
            continue
        seen.add(key)
        inputs.append({"path": rec.source, "sha256": rec.sha256, "motor": rec.motor, "n_samples": rec.n,
                       "synthetic": bool(rec.meta.get("synthetic", False)),
                       **({"truth": rec.meta["truth"]} if "truth" in rec.meta else {})})
    report = {
        "schema": SCHEMA,
        "motor": first,
        **motors[first],
        "motors": motors,
        "provenance": provenance(inputs, options),
    }
    return _jsonable(report)


def write_report(report: dict, path: str | Path) -> Path:
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(json.dumps(report, indent=2, sort_keys=False) + "\n")
    return path


def read_report(path: str | Path) -> dict:
    """Load and check a fit report; ReportError names the first bad field."""
    path = Path(path)
    if not path.exists():
        raise ReportError(f"{path}: no such fit report")
    try:
        report = json.loads(path.read_text())
    except (json.JSONDecodeError, UnicodeDecodeError) as exc:
        raise ReportError(f"{path}: not valid JSON ({exc})") from None
    if not isinstance(report, dict):
        raise ReportError(f"{path}: fit report must be a JSON object")
    if report.get("schema") != SCHEMA:
        raise ReportError(f"{path}: field 'schema' is {report.get('schema')!r}, expected {SCHEMA!r}")
    params = report.get("params")
    if not isinstance(params, dict):
        raise ReportError(f"{path}: field 'params' is missing or not an object")
    for name in FIT_PARAMS:
        entry = params.get(name)
        if not isinstance(entry, dict) or "value" not in entry:
            raise ReportError(f"{path}: field 'params.{name}.value' is missing")
        value = entry["value"]
        if not isinstance(value, (int, float)) or not math.isfinite(value):
            raise ReportError(f"{path}: field 'params.{name}.value' is not a finite number ({value!r})")
    report["sha256"] = sha256_file(path)
    report["path"] = str(path)
    return report


def format_table(motor: str, result: FitResult, breakaway: dict) -> str:
    """Human-readable result table for one motor."""
    lines = [f"motor {motor}  model {result.model}  ({result.metrics['n_samples']} samples, "
             f"{result.metrics['n_recordings']} recording(s))"]
    lines.append(f"  {'param':<6}{'value':>12}{'95% CI':>28}  units")
    for name, p in result.params.items():
        lines.append(f"  {name:<6}{p.value:>12.5g}   [{p.ci95[0]:>11.5g}, {p.ci95[1]:>11.5g}]  {p.units}")
    bp, bn = breakaway["pos"].get("tau"), breakaway["neg"].get("tau")
    fmt = lambda x: "n/a" if x is None else f"{x:.4g}"  # noqa: E731
    lines.append(f"  breakaway from ramp: +{fmt(bp)} / -{fmt(bn)} N m "
                 f"({breakaway['pos']['n_events']}+{breakaway['neg']['n_events']} events)")
    ho = result.heldout
    if "nrmse" in ho:
        lines.append(f"  held-out (last {ho['fraction']:.0%}): NRMSE {ho['nrmse']:.4f}  fit {ho['fit_percent']:.2f} %  "
                     f"RMSE {ho['rmse']:.4g} rad/s")
    wt = result.whiteness
    lines.append(f"  residual: RMSE {result.metrics['rmse']:.4g} rad/s, whiteness Ljung-Box p={wt['ljung_box_p']:.3g} "
                 f"({'white' if wt['white'] else 'NOT white: unmodelled dynamics?'})")
    lines.append(f"  solver: {result.solver['status']}, {result.solver['iterations']} iterations, "
                 f"fit {result.metrics['fit_time_s']:.2f} s")
    return "\n".join(lines)
