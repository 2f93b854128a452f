"""The HTML report of a motor diagnosis (torque-commanded or DC motor): the verdict, the baseline and final
model with held-out scores, the shared diagnosis tables, and interactive plots of the measured velocity
against the baseline and the improved model over time (located mismatch windows shaded, the held-out part
marked), the residual against velocity and wheel angle, and the residual's spectrum."""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
from scipy import signal

from sysid.diagnosis.plots import _binned
from sysid.diagnosis.selection import Diagnosis
from sysid.fit.report import UNITS
from sysid.report.html import Num, Page, Panel, Trace, flat_rows, pointer, time_figure, xy_figure
from sysid.report.sections import diagnosis_sections, verdict_line, warnings_section

SHOWN = ("baseline", "final_model", "mismatch", "mismatch_baseline", "mujoco", "noise_qd", "holdout_fraction")


def motor_verdict(report: dict) -> tuple[str, str]:
    """The verdict line: the verdict, the final model and its held-out NRMSE against the baseline's."""
    b, f = report["baseline"], report["final_model"]
    return verdict_line(
        report,
        f"final model {f['model']}; held-out NRMSE {b['heldout_nrmse']:.4g} (baseline) -> "
        f"{f['heldout_nrmse']:.4g} (final)",
    )


def model_rows(report: dict, diag: Diagnosis) -> list[list]:
    """``[which, model, parameter, value, units]`` rows of the baseline and the final model."""
    units = {**UNITS, **{p.name: p.units for e in diag.final.effects for p in e.parameters}}
    rows = []
    for key in ("baseline", "final_model"):
        for name, v in report[key]["params"].items():
            rows.append([key, report[key]["model"], name, Num(v, pointer(key, "params", name)), units.get(name, "")])
    return rows


def motor_diagnosis_page(r: dict, diag: Diagnosis, dt: float, command: Sequence[str] | None = None) -> Page:
    """The page of a motor diagnosis: ``r`` its report (JSON-safe, as written), ``diag`` the diagnosis with its
    residuals, ``dt`` [s] the recordings' sample period (for the spectrum)."""
    page = Page("Motor diagnosis", *motor_verdict(r))
    page.table(
        "Held-out score before and after",
        ["model", "name", "held-out NRMSE"],
        [
            [k, r[k]["model"], Num(r[k]["heldout_nrmse"], pointer(k, "heldout_nrmse"))]
            for k in ("baseline", "final_model")
        ],
        note=f"NRMSE of the free-run velocity on the held-out last {100 * r['holdout_fraction']:.0f} % "
        f"(noise level {r['noise_qd']:.3g} rad/s).",
    )
    _figures(page, r, diag, dt)
    page.table("Models: parameters", ["model", "name", "parameter", "value", "units"], model_rows(r, diag))
    page.records("Located mismatch of the baseline", r.get("mismatch_baseline", []), "/mismatch_baseline", ("kind",))
    page.records("Mismatch left by the final model", r.get("mismatch", []), "/mismatch", ("kind",))
    diagnosis_sections(page, r, SHOWN)
    if "mujoco" in r:
        page.table("MuJoCo bench replay (held-out)", ["item", "value"], flat_rows(r["mujoco"], "/mujoco"))
    warnings_section(page, r)
    page.provenance(r.get("provenance"), "/provenance", command)
    return page


def mismatch_windows(report: dict) -> list[tuple[float, float]]:
    """Every located time window [s] of the baseline's mismatch."""
    return [(float(a), float(b)) for m in report.get("mismatch_baseline", []) for a, b in m.get("t_ranges", [])]


def _figures(page: Page, r: dict, diag: Diagnosis, dt: float) -> None:
    r0, r1 = diag.residual_before, diag.residual_after
    base, final = "baseline (coulomb_viscous)", f"final ({diag.final.name})"
    w = r0.w
    t = r0.t[w]
    split = float(r["holdout_fraction"])
    t_split = float(r0.t[0] + (1 - split) * (r0.t[-1] - r0.t[0]))
    panels = [
        Panel(
            "qd [rad/s]",
            [
                Trace("measured", t, r0.v[w], "measured", markers=True),
                Trace(base, t, r0.sim[w], "baseline"),
                Trace(final, r1.t[r1.w], r1.sim[r1.w], "improved"),
            ],
        ),
        Panel(
            "measured - simulated [rad/s]",
            [Trace(base, t, r0.free_run[w], "baseline"), Trace(final, r1.t[r1.w], r1.free_run[r1.w], "improved")],
        ),
    ]
    page.figure(
        "Velocity over time: measured, baseline and final model (free run)",
        time_figure(panels, shade=mismatch_windows(r), heldout_from=t_split),
        note="Orange: the time windows where the baseline's residual departs from the noise (located mismatch).",
    )
    m = r0.moving
    for x0, x1, xlabel, mask in (
        (r0.v, r1.v, "qd [rad/s]", w),
        (np.mod(r0.q, 2 * np.pi), np.mod(r1.q, 2 * np.pi), "wheel angle mod 2 pi [rad]", m),
    ):
        traces = []
        for x, res, name, color in ((x0, r0, base, "baseline"), (x1, r1, final, "improved")):
            c, mean = _binned(x[mask], res.torque[mask])
            traces.append(Trace(f"{name}, bin mean", c, mean, color))
        page.figure(f"One-step residual torque against {xlabel}", xy_figure(traces, xlabel, "residual torque [N m]"))
    traces = []
    for res, name, color in ((r0, base, "baseline"), (r1, final, "improved")):
        f, p = signal.welch(np.where(res.w, res.free_run, 0.0), fs=1 / dt, nperseg=min(1024, res.free_run.size))
        traces.append(Trace(name, f[1:], p[1:], color))
    page.figure("Residual spectrum", xy_figure(traces, "frequency [Hz]", "PSD [(rad/s)^2/Hz]", log_y=True))
