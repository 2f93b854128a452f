"""One robot recording diagnosed end to end, as ``ballbot diagnose`` runs it.

:func:`diagnose_robot_recording` reads the recording (a foreign log through its column map), picks the
model to diagnose against (:func:`robot_sysid.diagnosis.model.diagnosis_model`), diagnoses it
(:func:`robot_sysid.diagnosis.diagnose.diagnose_robot`), adds the provenance and, when asked, writes the
improved MJCF and scores it on the same held-out restarts.
"""

from __future__ import annotations

import json
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

from robot_sysid.diagnosis.diagnose import RobotDiagnosisOptions, diagnose_robot
from robot_sysid.diagnosis.effects import RobotDiagnosisError
from robot_sysid.diagnosis.model import (
    check_recording_model,
    confirm_written,
    diagnosis_model,
    split_delays,
    wheel_torque_limits,
    write_improved,
)
from robot_sysid.diagnosis.plots import robot_diagnosis_plots
from robot_sysid.diagnosis.report import RobotDiagnosis, format_report
from robot_sysid.diagnosis.wiring import wiring_check
from robot_sysid.recording import load_robot_recording
from robot_sysid.recording.sanity import robot_log_warnings
from sysid.provenance import provenance


class WiringError(RobotDiagnosisError):
    """The log's wheel order or signs contradict the model: one line with the ``--columns`` map that fits."""


def wiring_error(wiring: dict) -> WiringError:
    """The one-line refusal of a wiring that contradicts the model, with the column map that reads it right."""
    suggested = json.dumps(wiring["suggested_columns"], separators=(",", ":"))
    return WiringError(f"{wiring['message']}; the column map that fits: {suggested}")


class RobotWarningsError(RobotDiagnosisError):
    """``strict``: the recording or the diagnosis raised warnings (one line: how many, and each)."""


def strict_error(warnings: list[str]) -> RobotWarningsError:
    """The one-line error of ``strict`` for ``warnings``."""
    flat = " | ".join(" ".join(w.split()) for w in warnings)
    return RobotWarningsError(f"--strict: {len(warnings)} warning(s): {flat}")


@dataclass
class RobotDiagnosisRun:
    """A robot recording's diagnosis: the report and the result it was built from."""

    report: dict
    result: RobotDiagnosis

    def text(self) -> str:
        """The report as the console shows it."""
        return format_report(self.report)

    def plots(self, out_dir: str | Path) -> list[Path]:
        """Write the diagnosis plots into ``out_dir``; returns their paths."""
        return robot_diagnosis_plots(self.report, self.result, out_dir)


def diagnose_robot_recording(
    path: str,
    columns: str | None = None,
    model: str | None = None,
    robot_config: str | None = None,
    fit: str | None = None,
    horizon_s: float | None = None,
    stride_s: float | None = None,
    write_model: str | None = None,
    note: Callable[[str], None] | None = None,
    strict: bool = False,
    wiring: bool = True,
) -> RobotDiagnosisRun:
    """Diagnose the robot recording at ``path`` (``columns``: the column map of a foreign log).

    ``model`` / ``robot_config`` / ``fit``: the model to diagnose against (at most one; default the generated
    asRoBallet robot). ``horizon_s``, ``stride_s`` [s]: the prediction horizon and the time between restarts
    (defaults of :class:`RobotDiagnosisOptions`). ``write_model``: write the improved MJCF there and score it.
    ``note`` receives each warning about the recording and the verdict (the report's ``warnings``).
    ``strict``: any warning is an error instead (:class:`RobotWarningsError`, one line), raised before the
    diagnosis for the recording's warnings and after it for the verdict's.
    ``wiring``: check the log's wheel order and signs against the model before any fit
    (:func:`robot_sysid.diagnosis.wiring.wiring_check`, a few seconds); a wiring that contradicts the model is
    refused (:class:`WiringError`, one line with the ``--columns`` map that fits), not diagnosed as physics.
    """
    rec = load_robot_recording(path, columns=columns)
    for message in rec.warnings:
        if note and not strict:  # under strict the one error line carries them all
            note(message)
    inputs = [{"path": rec.source, "sha256": rec.sha256}]
    spec, src, model_input = diagnosis_model(model, robot_config, fit)
    if model_input:
        inputs.append(model_input)
    m, base_path = split_delays(spec)
    # before any work: the wheel count, the torque unit, then what is off in the log (sanity)
    for message in [*check_recording_model(rec, m), *robot_log_warnings(rec, wheel_torque_limits(m))]:
        rec.warnings.append(message)
        if note and not strict:  # under strict the one error line carries them all
            note(message)
    if strict and rec.warnings:
        raise strict_error(rec.warnings)
    wiring_result = wiring_check(rec, m, base_path) if wiring else None
    if wiring_result is not None and not wiring_result["consistent"]:
        raise wiring_error(wiring_result)
    kw = {"horizon_s": horizon_s} if horizon_s else {}
    options = RobotDiagnosisOptions(base_path=base_path, stride_s=stride_s, **kw)
    report, result = diagnose_robot(rec, m, options)
    report["model"] = src
    report["wiring"] = wiring_result
    for message in report["warnings"]:
        if note and not strict:  # under strict the one error line carries them all
            note(message)
    report["warnings"] = [*rec.warnings, *report["warnings"]]
    if strict and report["warnings"]:
        raise strict_error(report["warnings"])
    report["recording"]["partial"] = bool(rec.meta.get("truncated"))  # a cut-off MCAP, read up to its last chunk
    if report["recording"]["partial"]:
        report["recording"]["partial_reason"] = str(rec.meta.get("truncated_reason", ""))
    params = {"horizon_s": options.horizon_s, "stride_s": report["prediction"]["stride_s"], "columns": columns}
    report["provenance"] = provenance(inputs, params)
    if write_model:
        out, notes = write_improved(spec, report, write_model, {"recording": inputs[0]})
        report["written_model"] = confirm_written(out, m, base_path, report, result)
        report["written_model"]["changes"] = notes
    return RobotDiagnosisRun(report, result)
