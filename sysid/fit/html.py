"""The HTML report of ``ballbot fit``: per motor its parameters with 95 % intervals, the fit and held-out scores,
the residual's whiteness, and the measured against simulated signal (velocity; a servo's angle) over time."""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

import numpy as np

from sysid.fit.problem import FitResult
from sysid.fit.servo_plots import torque_off_spans
from sysid.report.html import PARAM_COLUMNS, Num, Page, Panel, Trace, flat_rows, param_rows, pointer, time_figure

SHOWN = ("model", "params", "metrics", "breakaway", "solver")  # block keys with a section of their own


def fit_verdict(report: dict) -> tuple[str, str]:
    """The line a person reads first, and its tone: per motor the model, whether the solver converged, the
    held-out fit and whether the residual is white."""
    parts, good = [], True
    for m, blk in report["motors"].items():
        met = blk.get("metrics", {})
        ho = met.get("heldout", {})
        solved = bool(blk.get("solver", {}).get("success", False))
        white = met.get("whiteness", {}).get("white")
        good = good and solved and white is not False
        score = f"held-out fit {ho['fit_percent']:.2f} %" if ho.get("fit_percent") is not None else "no hold-out"
        if ho.get("mae_mrad") is not None:
            score = f"held-out angle MAE {ho['mae_mrad']:.3g} mrad"
        parts.append(
            f"motor {m}: {blk['model']} {'converged' if solved else 'did NOT converge'}, {score}"
            + ("" if white is None else ", residual white" if white else ", residual NOT white (ballbot diagnose)")
        )
    return "; ".join(parts), "good" if good else "neutral"


def fit_page(report: dict, results: dict[str, tuple[FitResult, dict]], command: Sequence[str] | None = None) -> Page:
    """The page of a fit ``report`` (as written by ``--json``) with the fits' traces from ``results``."""
    verdict, tone = fit_verdict(report)
    page = Page("Fit report", verdict, tone)
    for m, blk in report["motors"].items():
        base = pointer("motors", m)
        page.table(
            f"Motor {m}: parameters ({blk['model']})", PARAM_COLUMNS, param_rows(blk["params"], base + "/params")
        )
        if m in results:
            result = results[m][0]
            ho = blk.get("metrics", {}).get("heldout", {})
            frac = float(ho.get("fraction") or 0.0) if ho.get("by", "time") == "time" else 0.0
            for tr in result.traces:
                page.figure(f"Motor {m}: {Path(str(tr['recording'].source)).name}", _trace_figure(tr, result, frac))
        page.table(
            f"Motor {m}: scores (whole recording, held-out part, residual whiteness)",
            ["score", "value"],
            flat_rows(blk.get("metrics", {}), base + "/metrics"),
            note="heldout.*: the model refitted without the held-out part, scored on it (train_params: its values)",
        )
        page.table(
            f"Motor {m}: breakaway torque", ["item", "value"], flat_rows(blk.get("breakaway", {}), base + "/breakaway")
        )
        rest = flat_rows({k: v for k, v in blk.items() if k not in SHOWN}, base)
        if rest:
            page.table(f"Motor {m}: further results", ["item", "value"], rest)
    page.table(
        "Warnings", ["warning"], [[Num(w, pointer("warnings", i))] for i, w in enumerate(report.get("warnings", []))]
    )
    page.provenance(report.get("provenance"), "/provenance", command)
    return page


def _trace_figure(tr: dict, result: FitResult, holdout_fraction: float):
    """Measured against simulated (free run) and their difference for one recording of a fit."""
    t = np.asarray(tr["t"], float)
    servo = result.metrics.get("output") == "q"
    y, y_sim = (tr["q"], tr["q_sim"]) if servo else (tr["qd"], tr["qd_sim"])
    unit, name = ("rad", "q") if servo else ("rad/s", "qd")
    top = [
        Trace("measured", t, y, "measured", markers=True),
        Trace(f"simulated ({result.model})", t, y_sim, "improved"),
    ]
    if servo and tr.get("goal") is not None:
        top.insert(0, Trace("goal", t, tr["goal"], "other", dash="dot"))
    resid = np.asarray(y_sim, float) - np.asarray(y, float)
    panels = [
        Panel(f"{name} [{unit}]", top),
        Panel(f"simulated - measured [{unit}]", [Trace("residual", t, resid, "baseline")]),
    ]
    heldout = None
    if 0.0 < holdout_fraction < 1.0 and t.size > 2:
        heldout = float(t[min(int(round(t.size * (1.0 - holdout_fraction))), t.size - 1)])
    off = torque_off_spans(t, tr["recording"].torque_enable) if servo else []
    return time_figure(panels, heldout_from=heldout, grey=off, grey_label="torque off")
