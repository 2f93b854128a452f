"""One servo's logs diagnosed end to end, as ``ballbot diagnose`` runs it, and the report's console text.

:func:`diagnose_servo_logs` runs the closed-loop servo diagnosis (:func:`sysid.diagnosis.servo.diagnose_servo`),
replays the held-out recordings on the MuJoCo pendulum rig (:func:`model_gen.servo_replay.mujoco_replay`,
writing that rig when asked) and adds the provenance; :func:`format_report` is the text printed for a servo
diagnosis report.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path

from model_gen.servo_replay import mujoco_replay
from sysid.diagnosis.servo import diagnose_servo
from sysid.fit.servo_plots import servo_diagnosis_plots
from sysid.provenance import provenance
from sysid.recording.base import Recording


@dataclass
class ServoDiagnosisRun:
    """A servo's diagnosis: the report (with its MuJoCo replay and provenance) and the logs it was made from."""

    report: dict
    recordings: list[Recording]

    def text(self) -> str:
        """The report as the console shows it."""
        return format_report(self.report)

    def plots(self, out_dir: str | Path) -> list[Path]:
        """Write the diagnosis plots into ``out_dir``; returns their paths."""
        return servo_diagnosis_plots(self.report, self.recordings, out_dir)


def diagnose_servo_logs(
    recordings: Sequence[Recording],
    holdout_by: str | None = None,
    holdout_value: str | None = None,
    write_model: str | Path | None = None,
    note: Callable[[str], None] | None = None,
) -> ServoDiagnosisRun:
    """Diagnose one servo's logs, held out by ``holdout_by`` (kp or trajectory) at ``holdout_value`` (defaults:
    :func:`sysid.diagnosis.servo.holdout_choice`); ``write_model``: write the final model's pendulum rig MJCF
    there. ``note`` receives each line of the report's ``warnings``: the units sanity layer's (the same checks
    as ``ballbot fit``, run first by :func:`sysid.diagnosis.servo.diagnose_servo`), a fitted motor implausible
    for its family, and what the logs lack for a sharper diagnosis. FitError or
    RecordingError (one line) for bad input."""
    recordings = list(recordings)
    report = diagnose_servo(recordings, holdout_by, holdout_value, note=note)
    report["mujoco_replay"] = mujoco_replay(recordings, report, write_model)
    inputs = [{"path": p, "sha256": h} for p, h in dict.fromkeys((r.source, r.sha256) for r in recordings)]
    report["provenance"] = provenance(
        inputs,
        {
            "holdout_by": report["holdout"]["by"],
            "holdout_value": report["holdout"].get("value"),
            "holdout_fraction": report["holdout"].get("fraction"),
            "candidates": [c["effect"] for c in report["candidates"]],
            "rule": report["rule"],
        },
    )
    return ServoDiagnosisRun(report, recordings)


def format_report(r: dict) -> str:
    """The console text of a servo diagnosis report (with its MuJoCo replay)."""
    b, ho = r["baseline"], r["holdout"]
    held = f"{ho['by']} {ho['value']}" if "value" in ho else f"last {ho['fraction']:.0%} of each recording"
    lines = [f"verdict: {r['verdict']}"]
    lines.append(
        "baseline coulomb_viscous+dc_motor: "
        + " ".join(f"{k}={b['params'][k]:.4g}" for k in ("kt", "R", "J", "Dc", "Dv"))
        + f"  held-out MAE {b['heldout_mae_mrad']:.3f} mrad ({held}; floor {r['floor']['mae_mrad']:.3f} mrad)"
    )
    for c in r["candidates"]:
        lines.append(
            f"candidate {c['effect']}: held-out MAE {c['heldout_mae_mrad']:.3f} mrad "
            f"({100 * c['relative_change']:+.1f} %), {'accepted' if c['accepted'] else 'rejected'}: {c['reason']}"
        )
    for i, f in enumerate(r["findings"], 1):
        params = ", ".join(f"{k}={v:.4g} {f['units'][k]}" for k, v in f["params"].items())
        lines.append(
            f"finding {i}: {f['effect']} ({params})  held-out MAE {f['heldout_mae_mrad_before']:.3f} -> "
            f"{f['heldout_mae_mrad_after']:.3f} mrad"
        )
        lines.append(f"    in MJCF: {f['mjcf']}")
        for alt in f["evidence"].get("indistinguishable_from", []):
            lines.append(f"    as well explained by {alt} (held-out MAE within the floor margin)")
    for f in r["partial"]:
        lines.append(
            f"partial (does not explain the residual): {f['effect']}  held-out MAE "
            f"{f['heldout_mae_mrad_before']:.3f} -> {f['heldout_mae_mrad_after']:.3f} mrad"
        )
    for n in r["not_tested"]:
        lines.append(f"not tested: {n['effect']}: {n['reason']}")
    mj = r.get("mujoco_replay")
    if mj and "skipped" in mj:
        lines.append(f"MuJoCo replay skipped: {mj['skipped']}")
    elif mj:
        b, f = mj["baseline"], mj["final"]
        lines.append(
            f"MuJoCo pendulum replay (held-out): MAE {b['heldout_mae_mrad_mujoco']:.3f} mrad baseline -> "
            f"{f['heldout_mae_mrad_mujoco']:.3f} {f['model']} (reference simulator "
            f"{b['heldout_mae_mrad_reference']:.3f} -> {f['heldout_mae_mrad_reference']:.3f})"
            + (f"; not expressible natively: {', '.join(f['not_native'])}" if f["not_native"] else "")
            + (f"; model {mj['model_path']}" if mj.get("model_path") else "")
        )
    lines.append(f"diagnosis took {r['time_s']:.1f} s")
    return "\n".join(lines)
