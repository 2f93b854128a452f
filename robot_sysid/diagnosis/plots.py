"""Plots of a robot diagnosis: predicted vs recorded signals before and after, and the error located in time."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from robot_sysid.diagnosis.fit import window_costs
from robot_sysid.diagnosis.report import RobotDiagnosis
from sysid.output import pyplot, save_figure


def robot_diagnosis_plots(report: dict, result: RobotDiagnosis, out_dir: str | Path) -> list[Path]:
    """Write ``robot_predictions.png`` and ``robot_error_in_time.png`` into ``out_dir``; returns their paths."""
    plt = pyplot()
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    rec, nominal, final, scales = result.rec, result.nominal, result.final, result.scales
    windows, test = result.windows, result.test
    wc0 = window_costs(nominal.prediction, scales)
    held = np.flatnonzero(test)
    pick = held[np.argsort(-wc0[held])[:3]] if held.size else np.arange(min(3, len(wc0)))
    rows = (
        ("tilt", 1, "pitch [rad]"),
        ("tilt", 0, "roll [rad]"),
        ("gyro", 1, "gyro y [rad/s]"),
        ("wheel_rate", 0, "wheel 0 rate [rad/s]"),
    )
    fig, axes = plt.subplots(len(rows), len(pick), figsize=(4 * len(pick) + 1, 9), sharex="col", squeeze=False)
    H = windows.horizon
    for col, w in enumerate(pick):
        k0 = int(windows.start[w])
        t = rec.t[k0 + 1 : k0 + H + 1]
        for row, (sig, c, label) in enumerate(rows):
            ax = axes[row, col]
            ax.plot(t, nominal.prediction.measured[sig][w, :, c], "k-", lw=1.2, label="recorded")
            ax.plot(t, nominal.prediction.predicted[sig][w, :, c], "r--", lw=1, label="nominal")
            ax.plot(t, final.prediction.predicted[sig][w, :, c], "b-", lw=1, label="improved")
            if col == 0:
                ax.set_ylabel(label)
        axes[-1, col].set_xlabel("t [s]")
    axes[0, 0].legend(loc="best", fontsize=8)
    names = ", ".join(report["improved"]["effects"]) or "no effect"
    fig.suptitle(f"prediction from measured states, worst held-out restarts (improved: {names})")
    p1 = save_figure(fig, out / "robot_predictions.png")

    fig, ax = plt.subplots(figsize=(10, 4))
    ts = rec.t[windows.start]
    ax.semilogy(ts, wc0, "r.", ms=4, label="nominal")
    ax.semilogy(ts, window_costs(final.prediction, scales), "b.", ms=4, label="improved")
    floor = np.median(window_costs(result.floor, scales))
    ax.axhline(floor, color="k", ls=":", label="floor (median)")
    for a, b in report["mismatch"]["t_ranges"]:
        ax.axvspan(a, b, color="orange", alpha=0.15)
    ax.set_xlabel("restart time [s]")
    ax.set_ylabel("normalised squared error")
    ax.set_title(f"where the prediction misses (verdict: {report['verdict']})")
    ax.legend(fontsize=8)
    p2 = save_figure(fig, out / "robot_error_in_time.png")
    return [p1, p2]
