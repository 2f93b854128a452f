"""The HTML report of a servo-log diagnosis: the verdict, held-out angle errors of the baseline and the final
model, their parameters, every candidate scored, the shared diagnosis tables, and per held-out recording the
measured angle against both models' simulations and their errors over time (torque-off spans shaded)."""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

import numpy as np

from sysid.fit.servo_plots import BASELINE_MODEL, servo_diagnosis_traces, torque_off_spans
from sysid.recording.base import Recording
from sysid.report.html import Num, Page, Panel, Trace, flat_rows, pointer, time_figure
from sysid.report.sections import diagnosis_sections, verdict_line, warnings_section

SHOWN = ("baseline", "final_model", "candidates", "holdout", "mujoco_replay", "kind")


def servo_verdict(report: dict) -> tuple[str, str]:
    """The verdict line: the verdict, the final model and the held-out angle MAE before and after."""
    b, f = report["baseline"], report["final_model"]
    return verdict_line(
        report,
        f"final model {f['model']}; held-out angle MAE {b['heldout_mae_mrad']:.4g} mrad (baseline) -> "
        f"{f['heldout_mae_mrad']:.4g} mrad (final)",
    )


def servo_diagnosis_page(report: dict, recordings: Sequence[Recording], command: Sequence[str] | None = None) -> Page:
    """The page of a servo diagnosis ``report`` made from ``recordings``."""
    page = Page("Servo diagnosis", *servo_verdict(report))
    ho = report["holdout"]
    held = f"{ho['by']} {ho['value']}" if "value" in ho else f"the last {100 * ho['fraction']:.0f} % of each recording"
    page.table(
        "Held-out score before and after",
        ["model", "name", "held-out angle MAE [mrad]"],
        [
            [k, report[k]["model"], Num(report[k]["heldout_mae_mrad"], pointer(k, "heldout_mae_mrad"))]
            for k in ("baseline", "final_model")
        ],
        note=f"Held out: {held} ({len(ho.get('recordings', []))} recording(s)); the models are fitted on the rest.",
    )
    units = report["baseline"].get("units", {})
    rows = [
        ["baseline", n, Num(v, pointer("baseline", "params", n)), units.get(n, "")]
        for n, v in report["baseline"]["params"].items()
    ]
    rows += [
        ["final_model", n, Num(v, pointer("final_model", "train_params", n)), units.get(n, "")]
        for n, v in report["final_model"].get("train_params", {}).items()
    ]
    page.table("Models: parameters (fitted on the training part)", ["model", "parameter", "value", "units"], rows)
    page.records("Candidates scored on the held-out part", report.get("candidates", []), "/candidates", ("effect",))
    _figures(page, report, recordings)
    diagnosis_sections(page, report, SHOWN)
    if "mujoco_replay" in report:
        page.table(
            "MuJoCo pendulum rig replay", ["item", "value"], flat_rows(report["mujoco_replay"], "/mujoco_replay")
        )
    warnings_section(page, report)
    page.provenance(report.get("provenance"), "/provenance", command)
    return page


def _figures(page: Page, report: dict, recordings: Sequence[Recording]) -> None:
    final = report["final_model"]["model"]
    by_time = report["holdout"]["by"] == "time"
    for tr in servo_diagnosis_traces(report, recordings):
        t, q = tr["t"], np.asarray(tr["q"], float)
        top = [
            Trace("measured", t, q, "measured", markers=True),
            Trace(f"baseline ({BASELINE_MODEL})", t, tr["q_baseline"], "baseline"),
        ]
        err = [Trace(f"baseline ({BASELINE_MODEL})", t, 1000.0 * (tr["q_baseline"] - q), "baseline")]
        if final != BASELINE_MODEL:
            top.append(Trace(f"final ({final})", t, tr["q_final"], "improved"))
            err.append(Trace(f"final ({final})", t, 1000.0 * (tr["q_final"] - q), "improved"))
        fig = time_figure(
            [Panel("q [rad]", top), Panel("q_sim - q [mrad]", err)],
            heldout_from=float(t[tr["heldout"]][0]) if by_time else None,
            grey=torque_off_spans(t, tr["recording"].torque_enable),
            grey_label="torque off",
        )
        page.figure(
            f"Held-out {Path(str(tr['recording'].source)).name}",
            fig,
            note=f"Held-out MAE: baseline {tr['mae_baseline_mrad']:.4g} mrad, final {tr['mae_final_mrad']:.4g} mrad.",
        )
