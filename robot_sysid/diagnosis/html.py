"""The HTML report of a robot diagnosis: the verdict and its reason, held-out errors per signal before and
after (against the noise floor), the located mismatch, the shared diagnosis tables (findings, not tested,
tested one way, warnings, provenance), the error of every restart over time (mismatch windows shaded,
held-out restarts marked) and, per signal, the predictions from the restarts against the recording."""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from robot_sysid.diagnosis.fit import window_costs
from robot_sysid.diagnosis.predict import SIGNAL_COMPONENTS, SIGNAL_UNITS
from robot_sysid.diagnosis.report import RobotDiagnosis
from sysid.report.html import Num, Page, Panel, Trace, flat_rows, pointer, time_figure
from sysid.report.sections import diagnosis_sections, verdict_line, warnings_section

SHOWN = ("baseline", "improved", "noise_floor", "mismatch", "kind", "verdict_reason", "written_model", "screening")
FINDINGS = ("findings", "partial_findings", "rejected")


def robot_verdict(report: dict) -> tuple[str, str]:
    """The verdict line: the verdict, the effects of the improved model, the held-out cost before and after."""
    b, i = report["baseline"], report["improved"]
    effects = ", ".join(i.get("effects", [])) or "no effect"
    reason = f" ({report['verdict_reason']})" if report.get("verdict_reason") else ""
    return verdict_line(
        report,
        f"improved model: {effects}; held-out cost {b['heldout_cost']:.4g} (nominal) -> "
        f"{i['heldout_cost']:.4g} (improved){reason}",
    )


def score_rows(report: dict) -> list[list]:
    """Per signal: the held-out NRMSE of the nominal and the improved model and the noise floor's."""
    b, i, f = report["baseline"], report["improved"], report.get("noise_floor", {})
    rows = [
        [
            "cost (all signals)",
            Num(b["heldout_cost"], "/baseline/heldout_cost"),
            Num(i["heldout_cost"], "/improved/heldout_cost"),
            Num(f["cost"], "/noise_floor/cost") if "cost" in f else "–",
        ]
    ]
    for sig in b.get("heldout_nrmse", {}):
        rows.append(
            [
                f"{sig} NRMSE",
                Num(b["heldout_nrmse"][sig], pointer("baseline", "heldout_nrmse", sig)),
                Num(i["heldout_nrmse"][sig], pointer("improved", "heldout_nrmse", sig))
                if sig in i.get("heldout_nrmse", {})
                else "–",
                Num(f["nrmse"][sig], pointer("noise_floor", "nrmse", sig)) if sig in f.get("nrmse", {}) else "–",
            ]
        )
    return rows


def finding_param_rows(findings: list[dict], path: str) -> list[list]:
    """``[effect, parameter, value, units, 95 % interval, nominal]`` per parameter of each finding."""
    rows = []
    for i, f in enumerate(findings):
        here = f"{path}/{i}"
        for name, v in (f.get("params") or {}).items():
            ci, nominal = f.get("ci95", {}), f.get("nominal", {})
            rows.append(
                [
                    f.get("effect", ""),
                    name,
                    Num(v, f"{here}/params{pointer(name)}"),
                    (f.get("units") or {}).get(name, ""),
                    Num(ci[name], f"{here}/ci95{pointer(name)}") if name in ci else "–",
                    Num(nominal[name], f"{here}/nominal{pointer(name)}") if name in nominal else "–",
                ]
            )
    return rows


def robot_diagnosis_page(report: dict, result: RobotDiagnosis, command: Sequence[str] | None = None) -> Page:
    """The page of a robot diagnosis ``report`` and the result it was built from."""
    page = Page("Robot diagnosis", *robot_verdict(report))
    pred = report.get("prediction", {})
    page.table(
        "Held-out error before and after",
        ["score", "nominal model", "improved model", "noise floor"],
        score_rows(report),
        note=f"Prediction from measured states over {pred.get('horizon_s', '?')} s after each restart; "
        f"{pred.get('restarts_heldout', '?')} of {pred.get('restarts', '?')} restarts held out "
        f"({pred.get('split', '')}).",
    )
    _figures(page, report, result)
    for key in FINDINGS:
        if report.get(key):
            page.table(
                f"{key.replace('_', ' ').capitalize()}: parameters with units and 95 % intervals",
                ["effect", "parameter", "value", "units", "95 % interval", "nominal"],
                finding_param_rows(report[key], pointer(key)),
            )
        if key in report:
            page.records(
                f"{key.replace('_', ' ').capitalize()}", report[key], pointer(key), ("effect", "params", "mjcf")
            )
    diagnosis_sections(page, report, SHOWN + FINDINGS)
    mismatch = flat_rows(report.get("mismatch", {}), "/mismatch")
    page.table("Located mismatch of the nominal model", ["item", "value"], mismatch)
    for key in ("baseline", "improved", "noise_floor"):
        page.table(f"{key}: every score", ["item", "value"], flat_rows(report.get(key, {}), pointer(key)))
    if "written_model" in report:
        page.table(
            "Improved MJCF, scored on the same restarts",
            ["item", "value"],
            flat_rows(report["written_model"], "/written_model"),
        )
    warnings_section(page, report)
    page.provenance(report.get("provenance"), "/provenance", command)
    return page


def segments(t: np.ndarray, y: np.ndarray, mask: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The restarts ``mask`` selects of ``t`` and ``y`` (each restarts x horizon samples) as one trace, each
    restart's segment followed by a NaN so the line breaks between restarts."""
    gap = np.full((int(mask.sum()), 1), np.nan)
    return np.concatenate([t[mask], gap], axis=1).ravel(), np.concatenate([y[mask], gap], axis=1).ravel()


def _figures(page: Page, report: dict, result: RobotDiagnosis) -> None:
    rec, windows, test = result.rec, result.windows, np.asarray(result.test, bool)
    ts = rec.t[windows.start]
    c0 = window_costs(result.nominal.prediction, result.scales)
    c1 = window_costs(result.final.prediction, result.scales)
    floor = float(np.median(window_costs(result.floor, result.scales)))
    traces = [
        Trace("nominal, training restart", ts[~test], c0[~test], "baseline", markers=True),
        Trace("nominal, held-out restart", ts[test], c0[test], "#ff9896", markers=True),
        Trace("improved, held-out restart", ts[test], c1[test], "improved", markers=True),
        Trace("noise floor (median)", ts[[0, -1]], np.array([floor, floor]), "measured", dash="dot"),
    ]
    shade = [tuple(r) for r in report.get("mismatch", {}).get("t_ranges", [])]
    fig = time_figure([Panel("normalised squared error", traces)], xlabel="restart time [s]", shade=shade)
    fig.update_yaxes(type="log")
    page.figure("Where the prediction misses: error per restart over time", fig)
    H = windows.horizon
    k = windows.start[:, None] + np.arange(1, H + 1)[None, :]
    for sig, comps in SIGNAL_COMPONENTS.items():
        if sig not in result.nominal.prediction.measured:
            continue
        panels = []
        everyone = np.ones(len(windows.start), bool)
        for c, comp in enumerate(comps):
            meas = segments(rec.t[k], result.nominal.prediction.measured[sig][:, :, c], everyone)
            nom = segments(rec.t[k], result.nominal.prediction.predicted[sig][:, :, c], test)
            fin = segments(rec.t[k], result.final.prediction.predicted[sig][:, :, c], test)
            panels.append(
                Panel(
                    f"{comp} [{SIGNAL_UNITS[sig]}]",
                    [
                        Trace("recorded", *meas, "measured"),
                        Trace("nominal (held-out restarts)", *nom, "baseline"),
                        Trace("improved (held-out restarts)", *fin, "improved"),
                    ],
                )
            )
        page.figure(
            f"Predictions from the held-out restarts: {sig}",
            time_figure(panels, shade=shade),
            note="Each segment is one restart: the model started from the measured state and run over the horizon.",
        )
