"""Diagnosis plots (PNG): residual before/after over time, velocity and wheel angle; spectrum; overlay."""

from __future__ import annotations

from pathlib import Path

import numpy as np
from scipy import signal

from sysid.output import pyplot, save_figure


def _binned(x: np.ndarray, y: np.ndarray, bins: int = 48) -> tuple[np.ndarray, np.ndarray]:
    """Mean of y in equal-width bins of x (empty bins dropped)."""
    if x.size == 0:
        return x, y
    edges = np.linspace(x.min(), x.max() + 1e-12, bins + 1)
    k = np.clip(np.digitize(x, edges) - 1, 0, bins - 1)
    counts = np.bincount(k, minlength=bins)
    sums = np.bincount(k, y, minlength=bins)
    keep = counts > 5
    return (0.5 * (edges[:-1] + edges[1:]))[keep], sums[keep] / counts[keep]


def diagnosis_plots(diag, out_dir: str | Path, dt: float) -> list[Path]:
    plt = pyplot()
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    r0, r1 = diag.residual_before, diag.residual_after
    label0 = "baseline (coulomb_viscous)"
    label1 = f"improved ({diag.final.name})"
    paths = []

    fig, ax = plt.subplots(3, 1, figsize=(10, 8))
    w = r0.w
    ax[0].plot(r0.t[w], r0.free_run[w], lw=0.5, color="C0", label=label0)
    ax[0].plot(r1.t[w], r1.free_run[w], lw=0.5, color="C3", label=label1)
    ax[0].set_xlabel("t [s]")
    ax[0].set_ylabel("free-run residual [rad/s]")
    ax[0].legend(fontsize=8)
    m = r0.moving
    qw = np.mod(r0.q, 2 * np.pi)
    for axis, x, mask, xlabel in ((ax[1], r0.v, w, "qd [rad/s]"), (ax[2], qw, m, "wheel angle mod 2 pi [rad]")):
        for r, lab, c in ((r0, label0, "C0"), (r1, label1, "C3")):
            axis.plot(x[mask], r.torque[mask], ",", color=c, alpha=0.3)
            centres, means = _binned(x[mask], r.torque[mask])
            axis.plot(centres, means, "-", color=c, lw=1.5, label=f"{lab}, bin mean")
        axis.axhline(0, color="k", lw=0.5)
        axis.set_xlabel(xlabel)
        axis.set_ylabel("one-step residual torque [N m]")
        axis.legend(fontsize=8)
        spread = np.percentile(np.abs(r0.torque[mask]), 99) if np.any(mask) else 1.0
        axis.set_ylim(-1.2 * spread, 1.2 * spread)
    paths.append(save_figure(fig, out / "diagnose_residuals.png"))

    fig, ax = plt.subplots(figsize=(8, 4))
    for r, lab, c in ((r0, label0, "C0"), (r1, label1, "C3")):
        f, p = signal.welch(np.where(r.w, r.free_run, 0.0), fs=1 / dt, nperseg=1024)
        ax.semilogy(f, p, color=c, label=lab)
    ax.set_xlabel("frequency [Hz]")
    ax.set_ylabel("residual PSD [(rad/s)^2/Hz]")
    ax.legend(fontsize=8)
    paths.append(save_figure(fig, out / "diagnose_spectrum.png"))

    fig, ax = plt.subplots(figsize=(10, 4))
    ax.plot(r0.t[w], r0.v[w], ".", ms=1, color="0.5", label="measured")
    ax.plot(r0.t[w], r0.sim[w], lw=0.8, color="C0", label=label0)
    ax.plot(r1.t[w], r1.sim[w], lw=0.8, color="C3", label=label1)
    split = diag.report["holdout_fraction"]
    t_split = r0.t[0] + (1 - split) * (r0.t[-1] - r0.t[0])
    ax.axvline(t_split, color="k", ls="--", lw=0.8)
    ax.text(t_split, ax.get_ylim()[1], " held-out", va="top", fontsize=8)
    ax.set_xlabel("t [s]")
    ax.set_ylabel("qd [rad/s]")
    ax.legend(fontsize=8)
    paths.append(save_figure(fig, out / "diagnose_overlay.png"))
    return paths
