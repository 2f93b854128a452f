"""One motor's recordings diagnosed end to end, as ``ballbot diagnose`` runs it, and the report's console text.

:func:`diagnose_motor` picks the motor, diagnoses it (:func:`sysid.diagnosis.diagnose`, started from a fit
report's J, Dc, Dv when given), confirms the findings on the MuJoCo bench rig when an improved model is to
be written (:func:`model_gen.confirm.mujoco_confirmation`) and adds the provenance; :func:`format_report`
is the text printed for a motor diagnosis report.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path

from model_gen.confirm import mujoco_confirmation
from sysid.diagnosis.plots import diagnosis_plots
from sysid.diagnosis.selection import Diagnosis, diagnose
from sysid.fit.batch import group_by_motor
from sysid.fit.report import read_report
from sysid.provenance import provenance
from sysid.recording.base import Recording
from tribology.errors import FitError


@dataclass
class MotorDiagnosisRun:
    """A motor's diagnosis: the diagnosis (its ``report`` completed with warnings, MuJoCo and provenance) and
    the motor's recordings."""

    diagnosis: Diagnosis
    recordings: list[Recording]

    @property
    def report(self) -> dict:
        return self.diagnosis.report

    def text(self) -> str:
        """The report as the console shows it."""
        return format_report(self.report)

    def plots(self, out_dir: str | Path) -> list[Path]:
        """Write the diagnosis plots into ``out_dir``; returns their paths."""
        return diagnosis_plots(self.diagnosis, out_dir, self.recordings[0].dt)


def diagnose_motor(
    recordings: Sequence[Recording],
    motor: str | None = None,
    fit: str | None = None,
    holdout: float = 0.3,
    write_model: str | Path | None = None,
    note: Callable[[str], None] | None = None,
) -> MotorDiagnosisRun:
    """Diagnose ``motor``'s recordings (default: the only motor); FitError (one line) for bad input.

    ``fit``: a fit report whose J, Dc, Dv start the baseline. ``holdout``: the held-out share of the time
    split. ``write_model``: write the improved bench-rig MJCF there and replay the held-out data on it.
    ``note`` receives each warning about a recording.
    """
    groups = group_by_motor(recordings)
    if motor is None and len(groups) > 1:
        raise FitError(f"recordings hold motors {', '.join(groups)}; choose one with --motor")
    motor = motor or next(iter(groups))
    if motor not in groups:
        raise FitError(f"no recording of motor {motor!r} (found {', '.join(groups)})")
    recs = groups[motor]
    warnings = []
    for rec in recs:
        for message in rec.validate():
            warnings.append(message)
            if note:
                note(message)
    initial = None
    fit_info = None
    if fit:
        fit_report = read_report(fit)
        initial = {k: fit_report["params"][k]["value"] for k in ("J", "Dc", "Dv")}
        fit_info = {"path": fit_report["path"], "sha256": fit_report["sha256"]}
    diag = diagnose(recs, initial=initial, holdout=holdout)
    report = diag.report
    report["warnings"] = warnings
    if write_model:
        report["mujoco"] = mujoco_confirmation(diag, recs, write_model)
    inputs = [
        {"path": p, "sha256": h, "motor": m} for p, h, m in dict.fromkeys((r.source, r.sha256, r.motor) for r in recs)
    ]
    if fit_info:
        inputs.append({"fit_report": fit_info["path"], "sha256": fit_info["sha256"]})
    report["provenance"] = provenance(inputs, {"holdout": holdout, "motor": motor})
    return MotorDiagnosisRun(diag, recs)


def format_report(r: dict) -> str:
    """The console text of a motor diagnosis report (with its MuJoCo confirmation when there is one)."""
    lines = [f"verdict: {r['verdict']}"]
    b = r["baseline"]
    lines.append(
        f"baseline coulomb_viscous: J={b['params']['J']:.4g} Dc={b['params']['Dc']:.4g} "
        f"Dv={b['params']['Dv']:.4g}  held-out NRMSE {b['heldout_nrmse']:.4f}  (noise {r['noise_qd']:.3g} rad/s)"
    )
    for i, f in enumerate(r["findings"], 1):
        params = ", ".join(
            f"{k}={v:.4g}" if isinstance(v, float) else f"{k}={v}"
            for k, v in f["params"].items()
            if not isinstance(v, list)
        )
        lines.append(
            f"finding {i}: {f['effect']} ({params})  held-out NRMSE {f['heldout_nrmse_before']:.4f} -> "
            f"{f['heldout_nrmse_after']:.4f}"
        )
        lines.append(f"    in MJCF: {f['mjcf']}")
    for f in r.get("partial", []):
        lines.append(
            f"partial (does not explain the residual): {f['effect']}  held-out NRMSE "
            f"{f['heldout_nrmse_before']:.4f} -> {f['heldout_nrmse_after']:.4f}"
        )
    lines += [_mismatch_line(m) for m in r["mismatch"]]
    for n in r["not_tested"]:
        lines.append(f"not tested: {n['effect']}{' (' + n['variant'] + ')' if 'variant' in n else ''}: {n['reason']}")
    mj = r.get("mujoco")
    if mj:
        lines.append(
            f"MuJoCo bench replay (held-out): NRMSE {mj['heldout_nrmse_nominal']:.4f} nominal -> "
            f"{mj['heldout_nrmse_improved']:.4f} improved"
            + (f"; not expressible natively: {', '.join(mj['not_native'])}" if mj["not_native"] else "")
            + (f"; model {mj['model']}" if mj.get("model") else "")
        )
    lines.append(f"diagnosis took {r['time_s']:.1f} s")
    return "\n".join(lines)


def _mismatch_line(m: dict) -> str:
    """One located mismatch: its kind and where it lives (time ranges [s], angle range [rad], frequency, lag)."""
    where = []
    if "t_ranges" in m and m["t_ranges"]:
        where.append(
            "t "
            + ", ".join(f"{a:.2f}-{b:.2f}" for a, b in m["t_ranges"][:4])
            + (" ..." if len(m["t_ranges"]) > 4 else "")
            + " s"
        )
    if "q_range" in m:
        where.append(f"q {m['q_range'][0]:.2f}..{m['q_range'][1]:.2f} rad")
    if "freq_hz" in m:
        where.append(f"{m['freq_hz']:.2f} Hz")
    if "lag_s" in m:
        where.append(f"lag {m['lag_s'] * 1000:.0f} ms")
    if "harmonic" in m:
        where.append(f"{m['harmonic']} cycles/rev")
    return f"mismatch {m['kind']}: {'; '.join(where)}"
