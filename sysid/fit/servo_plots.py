"""Plots (PNG) of servo fits and servo diagnoses: measured vs simulated angle, and the angle error.

Angles are plotted in rad, errors in mrad (1e-3 rad), times in s from each recording's first sample.
Torque-off spans (the servo's ``torque_enable`` 0: the arm swings freely) are shaded grey; in a
diagnosis with a time hold-out a dotted line marks where the held-out tail starts.
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

import numpy as np

from sysid.fit.problem import FitResult
from sysid.fit.servo import servo_models
from sysid.fit.servo_sim import servo_run, simulate_batch
from sysid.output import pyplot, save_figure
from sysid.recording.base import Recording
from tribology.errors import FitError

BASELINE_MODEL = "coulomb_viscous+dc_motor"  # the reported model every servo model starts with


def torque_off_spans(t: np.ndarray, enable: np.ndarray | None) -> list[tuple[float, float]]:
    """(start, end) times [s] of each run of samples with the torque off (``enable`` < 0.5).

    A span ends at the next sample with the torque on (or at the last sample); none when
    ``enable`` is None.
    """
    if enable is None:
        return []
    t = np.asarray(t, float)
    off = np.asarray(enable, float) < 0.5
    edges = np.diff(np.concatenate([[0], off.astype(int), [0]]))
    starts, ends = np.flatnonzero(edges == 1), np.flatnonzero(edges == -1)  # ends: first sample back on
    return [(float(t[a]), float(t[min(b, t.size - 1)])) for a, b in zip(starts, ends)]


def _shade_torque_off(ax, t: np.ndarray, enable: np.ndarray | None) -> None:
    for i, (a, b) in enumerate(torque_off_spans(t, enable)):
        ax.axvspan(a, b, color="0.85", lw=0, zorder=0, label="torque off" if i == 0 else None)


def _title(rec: Recording) -> str:
    return Path(str(rec.source)).name


def _mae_mrad(q_sim: np.ndarray, q: np.ndarray, mask: np.ndarray | None = None) -> float:
    """Mean absolute angle error [mrad] of ``q_sim`` against ``q`` (both rad), over ``mask``'s samples."""
    e = np.abs(np.asarray(q_sim, float) - np.asarray(q, float))
    return 1000.0 * float(np.mean(e if mask is None else e[mask]))


def servo_fit_plots(result: FitResult, out_dir: str | Path, prefix: str = "fit") -> list[Path]:
    """Write the two plots of a servo fit (``result.metrics["output"] == "q"``); return their paths.

    ``{prefix}_position.png``: per recording the measured angle q, the angle simulated from the
    fitted values q_sim and the goal position, all in rad against t [s], torque-off spans shaded.
    ``{prefix}_position_error.png``: per recording q_sim - q [mrad] against t [s], its mean
    absolute error [mrad] over the whole recording in the legend.
    """
    if result.metrics.get("output") != "q":
        raise FitError("servo fit plots need a servo fit (simulated angle output)")
    plt = pyplot()
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    traces = result.traces
    paths = []

    fig, axes = plt.subplots(len(traces), 1, figsize=(10, 3.2 * len(traces)), squeeze=False)
    for ax, tr in zip(axes[:, 0], traces):
        rec = tr["recording"]
        _shade_torque_off(ax, tr["t"], rec.torque_enable)
        if tr.get("goal") is not None:
            ax.plot(tr["t"], tr["goal"], "--", lw=0.9, color="C2", label="goal")
        ax.plot(tr["t"], tr["q"], ".", ms=1.5, color="0.35", label="measured")
        ax.plot(tr["t"], tr["q_sim"], "-", lw=1.0, color="C3", label=f"simulated ({result.model})")
        ax.set_xlabel("t [s]")
        ax.set_ylabel("q [rad]")
        ax.set_title(_title(rec), fontsize=9)
        ax.legend(loc="best", fontsize=8, framealpha=0.7)
    paths.append(save_figure(fig, out / f"{prefix}_position.png"))

    fig, axes = plt.subplots(len(traces), 1, figsize=(10, 2.6 * len(traces)), squeeze=False)
    for ax, tr in zip(axes[:, 0], traces):
        rec = tr["recording"]
        _shade_torque_off(ax, tr["t"], rec.torque_enable)
        err = 1000.0 * (np.asarray(tr["q_sim"], float) - np.asarray(tr["q"], float))
        ax.plot(tr["t"], err, lw=0.7, color="C0", label=f"q_sim - q, MAE {_mae_mrad(tr['q_sim'], tr['q']):.3f} mrad")
        ax.axhline(0, color="k", lw=0.5)
        ax.set_xlabel("t [s]")
        ax.set_ylabel("error [mrad]")
        ax.set_title(_title(rec), fontsize=9)
        ax.legend(loc="best", fontsize=8, framealpha=0.7)
    paths.append(save_figure(fig, out / f"{prefix}_position_error.png"))
    return paths


def final_effects(model: str) -> tuple[str, ...]:
    """The effects of a servo model name ``coulomb_viscous+dc_motor[+effect...]``: ("latency",) for ``...+latency``."""
    if model != BASELINE_MODEL and not model.startswith(BASELINE_MODEL + "+"):
        raise FitError(f"servo model {model!r} does not start with {BASELINE_MODEL}")
    return tuple(model.split("+")[2:])


def servo_diagnosis_traces(report: dict, recordings: Sequence[Recording]) -> list[dict]:
    """The held-out recordings of a servo diagnosis, replayed with the baseline and the final model.

    One dict per held-out recording (``report["holdout"]["recordings"]``, matched on ``rec.label``):
    ``recording``, ``t`` [s from 0], ``q`` (measured), ``q_baseline``, ``q_final`` (simulated from
    ``report["baseline"]["params"]`` and ``report["final_model"]["train_params"]``) [rad],
    ``heldout`` (per sample, True where scored: the tail for a time hold-out, else every sample),
    ``mae_baseline_mrad`` and ``mae_final_mrad`` [mrad] on the held-out samples. Pooled over every
    held-out sample they are the report's ``heldout_mae_mrad`` (:func:`pooled_mae_mrad`).
    """
    ho = report["holdout"]
    by_label = {rec.label: rec for rec in recordings}
    missing = [label for label in ho["recordings"] if label not in by_label]
    if missing:
        raise FitError(f"held-out recording {missing[0]!r} is not among the diagnosed recordings")
    held = [by_label[label] for label in ho["recordings"]]
    runs = [servo_run(rec) for rec in held]
    final = report["final_model"]
    sims = {}
    for key, effects, params in (
        ("baseline", (), report["baseline"]["params"]),
        ("final", final_effects(final["model"]), final["train_params"]),
    ):
        friction, _ = servo_models(effects)
        values = {name: float(v) for name, v in params.items()}
        sims[key] = simulate_batch(friction, runs, [values])[0]
    traces = []
    for i, (rec, run) in enumerate(zip(held, runs)):
        if ho["by"] == "time":  # the split of sysid.fit.servo: the last `fraction` of each recording
            mask = ~(run.t < (1.0 - float(ho["fraction"])) * run.t[-1])
        else:
            mask = np.ones(run.t.size, bool)
        traces.append(
            {
                "recording": rec,
                "t": run.t,
                "q": run.q,
                "q_baseline": sims["baseline"][i],
                "q_final": sims["final"][i],
                "heldout": mask,
                "mae_baseline_mrad": _mae_mrad(sims["baseline"][i], run.q, mask),
                "mae_final_mrad": _mae_mrad(sims["final"][i], run.q, mask),
            }
        )
    return traces


def pooled_mae_mrad(traces: Sequence[dict], which: str) -> float:
    """Mean absolute error [mrad] of model ``which`` ("baseline" or "final") over every held-out sample."""
    n = [int(np.count_nonzero(tr["heldout"])) for tr in traces]
    return sum(tr[f"mae_{which}_mrad"] * k for tr, k in zip(traces, n)) / sum(n)


def servo_diagnosis_plots(report: dict, recordings: Sequence[Recording], out_dir: str | Path) -> list[Path]:
    """Write the two plots of a servo diagnosis into ``out_dir``; return their paths.

    ``servo_diagnosis_position.png``: per held-out recording the measured angle and the angles the
    baseline (Coulomb + viscous + DC motor) and the final model simulate from their training-part
    values, in rad against t [s]. ``servo_diagnosis_position_error.png``: their errors q_sim - q
    [mrad], each model's held-out MAE [mrad] in the legend. Torque-off spans are shaded; with a
    time hold-out a dotted line marks the start of the held-out tail (the MAE is over the tail).
    The final model is drawn only when it differs from the baseline.
    """
    plt = pyplot()
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    traces = servo_diagnosis_traces(report, recordings)
    final_model = report["final_model"]["model"]
    show_final = final_model != BASELINE_MODEL
    by_time = report["holdout"]["by"] == "time"
    paths = []

    def decorate(ax, tr) -> None:
        _shade_torque_off(ax, tr["t"], tr["recording"].torque_enable)
        if by_time:
            ax.axvline(float(tr["t"][tr["heldout"]][0]), color="C1", ls=":", lw=1.2, label="held out from here")
        ax.set_xlabel("t [s]")
        ax.set_title(_title(tr["recording"]) + ("" if show_final else "  (final model = baseline)"), fontsize=9)

    fig, axes = plt.subplots(len(traces), 1, figsize=(10, 3.2 * len(traces)), squeeze=False)
    for ax, tr in zip(axes[:, 0], traces):
        decorate(ax, tr)
        ax.plot(tr["t"], tr["q"], ".", ms=1.5, color="0.35", label="measured")
        ax.plot(tr["t"], tr["q_baseline"], "-", lw=1.0, color="C3", label=f"baseline ({BASELINE_MODEL})")
        if show_final:
            ax.plot(tr["t"], tr["q_final"], "-", lw=1.0, color="C0", label=f"final ({final_model})")
        ax.set_ylabel("q [rad]")
        ax.legend(loc="best", fontsize=8, framealpha=0.7)
    paths.append(save_figure(fig, out / "servo_diagnosis_position.png"))

    fig, axes = plt.subplots(len(traces), 1, figsize=(10, 2.6 * len(traces)), squeeze=False)
    for ax, tr in zip(axes[:, 0], traces):
        decorate(ax, tr)
        q = np.asarray(tr["q"], float)
        ax.plot(
            tr["t"],
            1000.0 * (tr["q_baseline"] - q),
            lw=0.7,
            color="C3",
            label=f"baseline, held-out MAE {tr['mae_baseline_mrad']:.3f} mrad",
        )
        if show_final:
            ax.plot(
                tr["t"],
                1000.0 * (tr["q_final"] - q),
                lw=0.7,
                color="C0",
                label=f"final, held-out MAE {tr['mae_final_mrad']:.3f} mrad",
            )
        ax.axhline(0, color="k", lw=0.5)
        ax.set_ylabel("q_sim - q [mrad]")
        ax.legend(loc="best", fontsize=8, framealpha=0.7)
    paths.append(save_figure(fig, out / "servo_diagnosis_position_error.png"))
    return paths
