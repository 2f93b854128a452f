"""Fit plots (PNG): measured vs simulated velocity, residual, friction curve tau vs qd."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from sysid.fit.problem import FitResult
from sysid.output import pyplot, save_figure


def fit_plots(result: FitResult, model, out_dir: str | Path, prefix: str = "fit") -> list[Path]:
    """Write the three fit plots for one motor; return their paths."""
    plt = pyplot()
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    paths = []
    traces = result.traces
    fig, axes = plt.subplots(len(traces), 1, figsize=(10, 3.2 * len(traces)), squeeze=False)
    for ax, tr in zip(axes[:, 0], traces):
        ax.plot(tr["t"], tr["qd"], ".", ms=1.5, color="0.5", label="measured")
        ax.plot(tr["t"], tr["qd_sim"], "-", lw=1.0, color="C3", label="simulated (free run)")
        ax.set_xlabel("t [s]")
        ax.set_ylabel("qd [rad/s]")
        ax.set_title(Path(str(tr["recording"].source)).name, fontsize=9)
        ax.legend(loc="upper right", fontsize=8)
    paths.append(save_figure(fig, out / f"{prefix}_velocity.png"))

    fig, axes = plt.subplots(len(traces), 1, figsize=(10, 2.6 * len(traces)), squeeze=False)
    for ax, tr in zip(axes[:, 0], traces):
        ax.plot(tr["t"], tr["qd"] - tr["qd_sim"], lw=0.6, color="C0")
        ax.axhline(0, color="k", lw=0.5)
        ax.set_xlabel("t [s]")
        ax.set_ylabel("residual [rad/s]")
    paths.append(save_figure(fig, out / f"{prefix}_residual.png"))

    fig, ax = plt.subplots(figsize=(6, 4.5))
    values = result.values()
    J = values["J"]
    for tr in traces:
        rec = tr["recording"]
        # friction torque seen in the data: tau - J*qdd on moving samples
        from scipy.signal import savgol_filter

        qd_s = savgol_filter(rec.qd, 31, 3)
        qdd = savgol_filter(rec.qd, 31, 3, deriv=1, delta=rec.dt)
        moving = np.abs(qd_s) > 0.2
        tau = np.asarray(model.applied_torque(values, rec.tau_cmd))  # N m (a voltage command through the motor)
        ax.plot(qd_s[moving], tau[moving] - J * qdd[moving], ".", ms=1.2, alpha=0.4, color="0.4")
    v_max = max(float(np.max(np.abs(tr["qd"]))) for tr in traces)
    v = np.linspace(-v_max, v_max, 801)
    ax.plot(v, model.friction_torque(values, v), color="C3", lw=1.5, label=f"fitted {result.model}")
    ax.set_xlabel("qd [rad/s]")
    ax.set_ylabel("friction torque tau - J qdd [N m]")
    ax.legend(fontsize=8)
    ax.grid(alpha=0.3)
    paths.append(save_figure(fig, out / f"{prefix}_friction_curve.png"))
    return paths
