"""Run the benchmark protocol: N trials per (task, level) on all cores, tables and plots.

Trials run in a ``concurrent.futures.ProcessPoolExecutor``; each worker loads the
model once and builds the controller from a picklable factory, so the LQR gains are
designed once in the parent and a PPO policy loads once per worker.
"""

from __future__ import annotations

import json
import os
import sys
import time
from collections.abc import Callable, Sequence
from concurrent.futures import ProcessPoolExecutor
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import mujoco
import numpy as np

from rl.benchmark.metrics import task_metrics
from rl.benchmark.trials import KnownCom, TrialResult, make_trials, run_trial
from rl.tasks import LEVEL_NAMES, Controller, TrialSpec
from sysid.output import write_atomic
from tribology.errors import BallbotError

# The paper's Table tab:Results_Benchmark (simulation, 50 trials each).
PAPER = {
    "lqr": {
        1: {"velocity": (100, (7.7, 6.0, 10.5), (9.5, 9.8, 12.7)), "station": (100, 8.7, 3.1)},
        2: {"velocity": (96, (8.0, 6.2, 10.4), (9.8, 10.1, 12.7)), "station": (18, 8.1, 2.9)},
        3: {"velocity": (56, (7.5, 5.9, 10.5), (9.1, 9.6, 12.7)), "station": (0, None, None)},
        4: {"velocity": (86, (23.1, 23.0, 10.8), (28.7, 27.7, 12.1)), "station": (6, 8.4, 3.3)},
    },
    "rl": {
        1: {"velocity": (100, (4.0, 3.8, 1.9), (7.1, 7.4, 2.4)), "station": (100, 4.5, 3.0)},
        2: {"velocity": (92, (3.8, 4.0, 1.9), (6.9, 7.4, 2.4)), "station": (100, 4.5, 2.9)},
        3: {"velocity": (100, (4.1, 3.8, 1.9), (7.2, 7.0, 2.4)), "station": (100, 4.3, 2.4)},
        4: {"velocity": (100, (6.6, 6.2, 1.7), (8.8, 8.9, 2.1)), "station": (100, 5.0, 3.1)},
    },
}


class BenchmarkError(BallbotError):
    """A benchmark run cannot be done as asked."""


@dataclass(frozen=True)
class LQRFactory:
    """Picklable controller factory: builds an LQRController from stored gains."""

    K: tuple[tuple[float, ...], ...]
    tilt_ref: tuple[float, float]
    options: tuple[tuple[str, Any], ...] = ()  # LQRController fields, e.g. (("static", True),)
    # against a wheel input delay (LQRDesign.controller_gains; empty: the model has none): the gain on the
    # command history (3 x 3h) and the predictor (10 x (10 + 3h)) whose output K acts on
    K_history: tuple[tuple[float, ...], ...] = ()
    predictor: tuple[tuple[float, ...], ...] = ()

    def __call__(self, m: mujoco.MjModel) -> Controller:
        from rl.control.lqr import LQRController

        kw = dict(self.options)
        if self.K_history:
            kw["K_history"] = np.asarray(self.K_history, float)
        if self.predictor:
            kw["predictor"] = np.asarray(self.predictor, float)
        return LQRController(K=np.asarray(self.K, float), tilt_ref=self.tilt_ref, **kw)


def lqr_factory(
    m: mujoco.MjModel, q: str | None = None, r: str | None = None, model_path: str | Path | None = None
) -> LQRFactory:
    """The LQR designed on ``m``; ``model_path`` (the MJCF of ``m``) rebuilds the delay-free design copy
    when the wheel motors have an actuator delay (without it, MuJoCo's copy of the last loaded XML)."""
    from rl.control.lqr import design

    d = design(m, q=q, r=r, source=model_path)
    g = {k: tuple(map(tuple, v.tolist())) for k, v in d.controller_gains().items()}
    return LQRFactory(tilt_ref=(float(d.z_eq[2]), float(d.z_eq[3])), **g)


def teacher_factory(
    m: mujoco.MjModel, task: str, q: str | None = None, r: str | None = None, model_path: str | Path | None = None
) -> LQRFactory:
    """The warm-start teacher (``rl.lqr.TEACHER_OPTIONS``) designed on ``m``; ``q`` replaces ``teacher_q(task)``."""
    import dataclasses

    from rl.control.lqr import teacher_options, teacher_q

    fac = lqr_factory(m, q if q else teacher_q(task), r, model_path)
    return dataclasses.replace(fac, options=teacher_options(m, task))


@dataclass(frozen=True)
class MPCFactory:
    """Picklable factory of the recovery MPC (``rl.control.mpc``): the teacher's state estimate and
    feed-forward (``teacher``) with a RecoveryQP on the tracking part of the reduced model."""

    teacher: LQRFactory
    A: tuple[tuple[float, ...], ...]  # TRACKING_STATE x TRACKING_STATE
    B: tuple[tuple[float, ...], ...]
    state_weights: tuple[float, ...]
    torque_weight: float
    horizon: int
    blocks: tuple[int, ...] | None = None
    # N m per wheel in the plan (None: the teacher's limit, at which the output is clipped)
    plan_limit: float | None = None

    def __call__(self, m: mujoco.MjModel) -> Controller:
        from rl.control.lqr import LQRController
        from rl.control.mpc import MPCController, RecoveryQP

        base = self.teacher(m)
        assert isinstance(base, LQRController)
        fields = {f: getattr(base, f) for f in ("K", "tilt_ref", *dict(self.teacher.options))}
        qp = RecoveryQP(
            A=np.asarray(self.A, float),
            B=np.asarray(self.B, float),
            Q=np.diag(self.state_weights),
            R=self.torque_weight * np.eye(3),
            horizon=self.horizon,
            limit=self.plan_limit or base.torque_limit,
            blocks=self.blocks,
        )
        return MPCController(**fields, qp=qp)


def mpc_factory(
    m: mujoco.MjModel,
    task: str,
    model_path: str | Path | None = None,
    state_weights: Sequence[float] | None = None,
    torque_weight: float | None = None,
    blocks: Sequence[int] | None = None,
    plan_limit: float | None = None,
) -> MPCFactory:
    """The recovery MPC designed on ``m``: the teacher of ``task`` (its state estimate, feed-forward and
    output limit) and the reduced linearization of the same design; by default the teacher's own cost
    (its Q on TRACKING_STATE, its R) and a plan limit of ``rl.control.mpc.DEFAULT_PLAN_LIMIT``."""
    from rl.control import mpc
    from rl.control.lqr import design, teacher_options, teacher_q

    if task != "velocity":
        raise BenchmarkError("the recovery MPC is a velocity-tracking controller (--task velocity)")
    d = design(m, q=teacher_q(task), source=model_path)
    if d.delay is not None:
        raise BenchmarkError("the recovery MPC does not model a wheel input delay; use lqr or lqr-teacher here")
    teacher = LQRFactory(
        K=tuple(map(tuple, d.K.tolist())),
        tilt_ref=(float(d.z_eq[2]), float(d.z_eq[3])),
        options=teacher_options(m, task),
    )
    A, B = mpc.tracking_model(d.A, d.B)
    q = np.diag(d.Q)[list(mpc.TRACKING_INDEX)] if state_weights is None else np.asarray(state_weights, float)
    blocks = tuple(int(b) for b in (blocks or mpc.DEFAULT_BLOCKS))
    return MPCFactory(
        teacher=teacher,
        A=tuple(map(tuple, A.tolist())),
        B=tuple(map(tuple, B.tolist())),
        state_weights=tuple(float(w) for w in q),
        torque_weight=float(np.diag(d.R).mean() if torque_weight is None else torque_weight),
        horizon=sum(blocks),
        blocks=blocks,
        plan_limit=float(mpc.DEFAULT_PLAN_LIMIT if plan_limit is None else plan_limit),
    )


# --------------------------------------------------------------------------- worker side
_W: dict[str, Any] = {}


def _init_worker(
    model_path: str, factory: Callable[[mujoco.MjModel], Controller], known_model_path: str | None = None
) -> None:
    os.environ.setdefault("OMP_NUM_THREADS", "1")
    m = mujoco.MjModel.from_xml_path(model_path)
    _W["model"] = m
    _W["controller"] = factory(m)
    _W["known_com"] = KnownCom(mujoco.MjModel.from_xml_path(known_model_path), m) if known_model_path else None


def _run(spec: TrialSpec) -> TrialResult:
    return run_trial(_W["model"], spec, _W["controller"], _W["known_com"])


def _progress(total: int, desc: str):
    try:
        from tqdm import tqdm

        return tqdm(total=total, desc=desc, unit="trial", file=sys.stderr, disable=None)
    except ImportError:  # pragma: no cover - tqdm is in the rl extra

        class _P:
            def update(self, n: int = 1) -> None: ...
            def close(self) -> None: ...

        return _P()


def run_trials(
    model_path: str | Path,
    specs: Sequence[TrialSpec],
    factory: Callable[[mujoco.MjModel], Controller],
    workers: int | None = None,
    progress: bool = True,
    desc: str = "trials",
    known_model_path: str | Path | None = None,
) -> list[TrialResult]:
    """Run ``specs`` on ``workers`` processes (default: all cores); results in spec order.
    ``known_model_path``: the robot model the controller's software knows (its x_COM, ``KnownCom``);
    default: the simulated model."""
    workers = workers or os.cpu_count() or 1
    model_path = str(model_path)
    # the simulated model's own file: its x_COM is the simulated one, so no second model to step
    known = str(known_model_path) if known_model_path and str(known_model_path) != model_path else None
    bar = _progress(len(specs), desc) if progress else None
    results: list[TrialResult] = []
    if workers <= 1 or len(specs) == 1:
        _init_worker(model_path, factory, known)
        for s in specs:
            results.append(_run(s))
            if bar:
                bar.update(1)
    else:
        with ProcessPoolExecutor(
            max_workers=min(workers, len(specs)), initializer=_init_worker, initargs=(model_path, factory, known)
        ) as ex:
            for r in ex.map(_run, specs, chunksize=1):
                results.append(r)
                if bar:
                    bar.update(1)
    if bar:
        bar.close()
    return results


# --------------------------------------------------------------------------- evaluation
def evaluate(
    model_path: str | Path,
    factory: Callable[[mujoco.MjModel], Controller],
    tasks: Sequence[str],
    levels: Sequence[int],
    trials: int,
    seed: int = 0,
    workers: int | None = None,
    progress: bool = True,
    controller_name: str = "lqr",
    velocity_reset: str = "rolling",
    known_model_path: str | Path | None = None,
) -> dict:
    """Run every (task, level) cell; return the JSON-able result table (with per-trial summaries).
    ``velocity_reset``: how the trials' initial velocities are set (rl.tasks.VELOCITY_RESETS);
    ``known_model_path``: the model whose masses give the controller's x_COM (default: ``model_path``)."""
    m = mujoco.MjModel.from_xml_path(str(model_path))
    cells: dict[str, dict] = {}
    all_results: dict[tuple[str, int], list[TrialResult]] = {}
    t0 = time.perf_counter()
    for level in levels:
        for task in tasks:
            specs = make_trials(task, level, trials, seed, m, velocity_reset=velocity_reset)
            t1 = time.perf_counter()
            desc = f"{task} L{level}"
            res = run_trials(model_path, specs, factory, workers, progress, desc, known_model_path=known_model_path)
            met = task_metrics(task, res)
            met.update(
                level=level,
                level_name=LEVEL_NAMES[level],
                wall_s=time.perf_counter() - t1,
                per_trial=[r.summary() for r in res],
            )
            cells[f"{task}/{level}"] = met
            all_results[(task, level)] = res
    out = {
        "schema": "ballbot-sysid/benchmark/1",
        "controller": controller_name,
        "model": str(model_path),
        "trials": trials,
        "seed": seed,
        "velocity_reset": velocity_reset,
        "known_model": str(known_model_path) if known_model_path else str(model_path),
        "workers": workers or os.cpu_count(),
        "cells": cells,
        "wall_s": time.perf_counter() - t0,
    }
    out["_results"] = all_results  # removed before writing JSON
    return out


def format_cell(x: Any, nd: int = 1) -> str:
    """A table cell: ``nd`` decimals, a list as space-separated values, None as '/'."""
    if x is None:
        return "/"
    if isinstance(x, (list, tuple)):
        return " ".join(format_cell(v, nd) for v in x)
    return f"{x:.{nd}f}"


def markdown_table(table: dict, paper_rows: str | None = None) -> str:
    """The paper's layout: one row per level, velocity (success, MAE, STD) and station (success, range, speed)."""
    head = (
        "| Method | Arm configuration | VT success (%) | VT MAE vx vy wz (cm/s, 1e-2 rad/s) | VT STD | "
        "SK success (%) | SK range (cm) | SK speed (cm/s) |\n|---|---|---|---|---|---|---|---|"
    )
    rows = [head]
    levels = sorted({c["level"] for c in table["cells"].values()})
    reset = table.get("velocity_reset", "rolling")
    where = "this model" if reset == "rolling" else f"this model, {reset} reset"
    for level in levels:
        v = table["cells"].get(f"velocity/{level}")
        s = table["cells"].get(f"station/{level}")
        vt = (format_cell(v["success_rate"], 0), format_cell(v["mae"]), format_cell(v["std"])) if v else ("-", "-", "-")
        sk = (
            (format_cell(s["success_rate"], 0), format_cell(s.get("range_cm")), format_cell(s.get("speed_cm_s")))
            if s
            else ("-", "-", "-")
        )
        rows.append(f"| {table['controller']} ({where}) | {LEVEL_NAMES[level]} | {' | '.join(vt)} | {' | '.join(sk)} |")
        if paper_rows:
            p = PAPER[paper_rows][level]
            pv, ps = p["velocity"], p["station"]
            rows.append(
                f"| {paper_rows.upper()} (paper) | {LEVEL_NAMES[level]} | {pv[0]} | {format_cell(pv[1])} | "
                f"{format_cell(pv[2])} | {ps[0]} | {format_cell(ps[1])} | {format_cell(ps[2])} |"
            )
    return "\n".join(rows)


def plot_trials(results: dict[tuple[str, int], list[TrialResult]], path: str | Path, n: int = 4) -> Path | None:
    """PNG of a few trials per cell: velocity vs command (velocity task), xy path (station task), tilt."""
    from sysid.output import pyplot

    plt = pyplot()

    keys = sorted(results)
    if not keys:
        return None
    fig, axes = plt.subplots(len(keys), 2, figsize=(11, 3.0 * len(keys)), squeeze=False)
    for row, key in enumerate(keys):
        task, level = key
        a0, a1 = axes[row]
        for r in results[key][:n]:
            t = r.t - r.t[0] if len(r.t) else r.t
            if task == "velocity":
                (ln,) = a0.plot(t, r.v_body[:, 0], lw=0.8, label=f"trial {r.spec.trial} vx")
                a0.axhline(r.spec.command[0], color=ln.get_color(), ls="--", lw=0.8)
                a0.plot(t, r.v_body[:, 1], lw=0.8, color=ln.get_color(), alpha=0.5)
                a0.axhline(r.spec.command[1], color=ln.get_color(), ls=":", lw=0.8)
            else:
                a0.plot(100 * r.pos[:, 0], 100 * r.pos[:, 1], lw=0.8, label=f"trial {r.spec.trial}")
                a0.plot(100 * r.pos[0, 0], 100 * r.pos[0, 1], "o", ms=3)
            a1.plot(
                t,
                np.degrees(np.abs(r.tilt).max(axis=1)),
                lw=0.8,
                label=f"trial {r.spec.trial}{'' if r.success else ' (fell)'}",
            )
        if task == "velocity":
            a0.set(xlabel="t [s]", ylabel="v_B x (solid), y (faded) [m/s]", title=f"velocity tracking, level {level}")
        else:
            a0.set(xlabel="x [cm]", ylabel="y [cm]", title=f"station keeping, level {level}")
            a0.plot(0, 0, "k+", ms=10)
            a0.set_aspect("equal", adjustable="datalim")
        a1.axhline(20, color="r", lw=0.8)
        a1.set(xlabel="t [s]", ylabel="max(|roll|, |pitch|) [deg]", title="tilt")
        a0.legend(fontsize=6)
        a1.legend(fontsize=6)
    fig.tight_layout()
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def write_outputs(
    table: dict,
    json_path: str | Path | None = None,
    md_path: str | Path | None = None,
    plot_path: str | Path | None = None,
    paper_rows: str | None = None,
) -> str:
    """Write JSON / Markdown / PNG as asked; return the Markdown table."""
    results = table.pop("_results", {})
    md = markdown_table(table, paper_rows)
    if json_path:
        write_atomic(json_path, json.dumps({**table, "markdown": md}, indent=2) + "\n")
    if md_path:
        Path(md_path).parent.mkdir(parents=True, exist_ok=True)
        Path(md_path).write_text(md + "\n")
    if plot_path and results:
        plot_trials(results, plot_path)
    table["_results"] = results
    return md


def default_model(path: str | Path | None = None, out_dir: str | Path | None = None) -> Path:
    """``path`` if given (must exist), else a freshly generated robot (no virtual joint, no fit)."""
    if path:
        p = Path(path)
        if not p.exists():
            raise BenchmarkError(f"{p}: no such model file")
        return p
    import tempfile

    import model_gen

    out = Path(out_dir or tempfile.mkdtemp(prefix="ballbot_eval_")) / "robot.xml"
    written, _ = model_gen.generate(None, kind="robot", virtual_joint=False, out=out, speed_seconds=0.05)
    return Path(written)


def lqr_station_demo(
    model_path: str | Path,
    trials: int = 3,
    seed: int = 0,
    level: int = 1,
    workers: int | None = None,
    progress: bool = False,
    design_path: str | Path | None = None,
) -> dict:
    """Short LQR station-keeping run for ``ballbot demo``: design on the model (or on ``design_path``), ``trials``
    trials on the model.

    Returns the station-keeping metrics dict (success_rate [%], range_cm, speed_cm_s,
    final_error_cm, wall_s, per_trial) plus ``"markdown"``, a one-row table.
    """
    model_path = Path(model_path)
    design_path = Path(design_path) if design_path is not None else model_path
    m = mujoco.MjModel.from_xml_path(str(design_path))
    factory = lqr_factory(m, model_path=design_path)
    name = "lqr" if design_path == model_path else f"lqr designed on {design_path.name}"
    table = evaluate(model_path, factory, ["station"], [level], trials, seed, workers, progress, controller_name=name)
    results = table.pop("_results")
    cell = table["cells"][f"station/{level}"]
    cell["markdown"] = markdown_table(table)
    cell["trials_run"] = len(results[("station", level)])
    return cell
