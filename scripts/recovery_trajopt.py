"""The best recovery found on the simulator itself: per benchmark trial, the wheel torques of the first
--horizon control periods optimised by iLQR through MuJoCo's derivatives (scripts/_trajopt.py), every wheel
within --limit, from the trial's true initial state (clairvoyant, no sensor noise in the plan), then the
LQR teacher for the rest of the trial. Both the teacher alone and plan + teacher run through the
benchmark's own trial loop (rl.benchmark.trials.run_trial), so the metrics are the benchmark's.

    python scripts/recovery_trajopt.py [--level 1] [--trials 50] [--seed 0] [--horizon 150]
        [--iterations 16] [--limit 2.2] [--handover 3.0] [--start best|teacher|mpc] [--workers 2]
        [--json OUT.json]

Prints success, MAE and STD of the teacher and of plan + teacher next to the paper's RL row.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import os
import sys
import time
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

os.environ.setdefault("OMP_NUM_THREADS", "1")  # one core per trial worker

import mujoco  # noqa: E402
import numpy as np  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

import _trajopt as trajopt  # noqa: E402  (this script's folder is on sys.path)

from model_gen.index import RobotIndex  # noqa: E402
from rl.benchmark.evaluate import PAPER, mpc_factory, teacher_factory  # noqa: E402
from rl.benchmark.metrics import tracking_errors, velocity_metrics  # noqa: E402
from rl.benchmark.trials import calibrate, make_trials, observe, reset_trial, run_trial, trial_model  # noqa: E402
from rl.tasks import CONTROL_DT, TILT_LIMIT  # noqa: E402

DEFAULT_MODEL = ROOT / "data/policies/velocity/eval_model.xml"


def feedback_mask(m: mujoco.MjModel, idx: RobotIndex) -> np.ndarray:
    """Feedback of the plan's forward pass on the torso, ball and wheel coordinates only (not the rollers,
    whose angles decide contact hand-overs the linearization does not see)."""
    keep = np.zeros(m.nv, bool)
    keep[idx.torso_dadr : idx.torso_dadr + 6] = True
    keep[idx.ball_dadr : idx.ball_dadr + 6] = True
    keep[list(idx.wheel_dofs)] = True
    return np.concatenate([keep, keep, np.ones(m.na, bool)]).astype(float)[None, None, :]


def handover_cost(mt: mujoco.MjModel, d0: mujoco.MjData, spec, idx: RobotIndex, controller, calib, periods: int, cost):
    """tail(state): the plan cost (_trajopt.RecoveryCost, running terms) of ``periods`` control
    periods of ``controller`` (reset for ``spec`` with ``calib``, sensors without noise) from ``state``;
    infinite if roll or pitch passes the benchmark's limit."""
    quiet = dataclasses.replace(spec, gyro_noise=0.0)
    period = trajopt.ControlPeriod(mt, d0, idx)
    lo, hi = calib.wheel_ctrlrange[:, 0], calib.wheel_ctrlrange[:, 1]

    def tail(state: np.ndarray) -> float:
        period.set_state(state)
        mujoco.mj_forward(mt, period.d)
        controller.reset(quiet, calib)
        rng, prev, total = np.random.default_rng(0), np.zeros(3), 0.0
        for _ in range(periods):
            prev = np.clip(controller.act(observe(mt, period.d, idx, quiet, rng, prev)), lo, hi)
            y = period.outputs(period.step(period.get_state(period.d), prev))
            if np.abs(y[list(trajopt.ROLL_PITCH)]).max() > TILT_LIMIT:
                return float("inf")
            total += cost.period_cost(y)
        return total

    return tail


def initial_guess(starts: dict, start: str, horizon, limit, mt, d, idx, cost, tail) -> tuple[str, np.ndarray]:
    """(name, torques) the iLQR starts from: the recorded torques of the controller ``start`` names, or with
    "best" the trial of lowest plan + hand-over cost that stayed up (the teacher's own trial always qualifies)."""
    period = trajopt.ControlPeriod(mt, d, idx)
    best = None
    for name, trial in starts.items():
        if start not in ("best", name) or not (trial.success or name == "teacher"):
            continue
        u = np.clip(trial.torque[:horizon], -limit, limit)
        if len(u) < horizon:  # fell before the end of the window: hold its last torques
            u = np.vstack([u, np.repeat(u[-1:], horizon - len(u), 0)])
        states, u, y = trajopt.rollout(period, u, limit)
        J = trajopt.plan_cost(cost, y, u) + tail(states[-1])
        if (name == "teacher" or np.isfinite(J)) and (best is None or J < best[0]):
            best = (J, name, u)
    if best is None:  # the named controller does not qualify: start from the teacher
        return initial_guess(starts, "teacher", horizon, limit, mt, d, idx, cost, tail)
    return best[1], best[2]


def one_trial(args: tuple) -> dict:
    model_path, spec, horizon, iterations, limit, handover_s, start = args
    m = mujoco.MjModel.from_xml_path(model_path)
    fac = teacher_factory(m, "velocity", model_path=model_path)
    t0 = time.perf_counter()
    teacher = run_trial(m, spec, fac(m))
    mt = trial_model(m, spec)
    idx = RobotIndex.from_model(mt)
    d = reset_trial(mt, spec, idx)
    ctl = fac(mt)
    cost = trajopt.RecoveryCost(command=spec.command, balance_tilt=tuple(ctl.tilt_ref))
    periods = int(round(handover_s / CONTROL_DT))
    tail = handover_cost(mt, d, spec, idx, ctl, calibrate(mt, d, idx), periods, cost)
    starts = {"teacher": teacher}
    if start in ("mpc", "best"):
        starts["mpc"] = run_trial(m, spec, mpc_factory(m, "velocity", model_path)(m))
    start_name, guess = initial_guess(starts, start, horizon, limit, mt, d, idx, cost, tail)
    plan = trajopt.optimize_recovery(
        mt, d, cost, guess, limit, iterations, feedback_mask=feedback_mask(mt, idx), tail=tail
    )
    planned = run_trial(m, spec, trajopt.PlannedRecovery(plan.torques, fac(m)))
    e_t = tracking_errors(teacher.v_body, teacher.wz_body, spec.command)
    e_p = tracking_errors(planned.v_body, planned.wz_body, spec.command)
    return {
        "teacher": teacher,
        "planned": planned,
        "row": {
            "trial": spec.trial,
            "success_teacher": teacher.success,
            "success_planned": planned.success,
            "sum_e2_teacher": (e_t**2).sum(0).tolist(),
            "sum_e2_planned": (e_p**2).sum(0).tolist(),
            "start": start_name,
            "sum_e2_starts": {
                k: (tracking_errors(r.v_body, r.wz_body, spec.command) ** 2).sum(0).tolist() for k, r in starts.items()
            },
            "cost_history": plan.cost_history,
            "iterations": plan.iterations,
            "line_search_steps": plan.info["line_search_steps"],
            "saturated_fraction": float((np.abs(plan.torques) > 0.95 * limit).mean()),
            "max_tilt_deg_planned": float(np.degrees(np.abs(planned.tilt).max())),
            "wall_s": time.perf_counter() - t0,
        },
    }


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--level", type=int, default=1, choices=(1, 2, 3, 4))
    ap.add_argument("--trials", type=int, default=50)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--model", default=str(DEFAULT_MODEL))
    ap.add_argument("--horizon", type=int, default=150, help="control periods planned (100 Hz)")
    ap.add_argument("--iterations", type=int, default=16)
    ap.add_argument("--limit", type=float, default=2.2, help="wheel torque limit of the plan [N m]")
    ap.add_argument(
        "--handover",
        type=float,
        default=3.0,
        help="s of the teacher after the plan whose tracking cost counts when a step is accepted",
    )
    ap.add_argument(
        "--start",
        choices=("teacher", "mpc", "best"),
        default="best",
        help="the iLQR's initial torques: the teacher's trial, the recovery MPC's, or the better of the two",
    )
    ap.add_argument("--workers", type=int, default=os.cpu_count() or 1)
    ap.add_argument("--json", default=None)
    a = ap.parse_args(argv)
    t0 = time.perf_counter()
    m = mujoco.MjModel.from_xml_path(a.model)
    specs = make_trials("velocity", a.level, a.trials, a.seed, m)
    jobs = [(a.model, s, a.horizon, a.iterations, a.limit, a.handover, a.start) for s in specs]
    with ProcessPoolExecutor(max_workers=a.workers) as ex:
        out = list(ex.map(one_trial, jobs, chunksize=1))
    rows = [o["row"] for o in out]
    res = {
        "teacher": velocity_metrics([o["teacher"] for o in out]),
        "planned": velocity_metrics([o["planned"] for o in out]),
    }
    paper = PAPER["rl"][a.level]["velocity"]
    fmt = lambda v: " ".join(f"{x:.1f}" for x in v) if v else "-"  # noqa: E731
    print(f"level {a.level}, {a.trials} trials, seed {a.seed}, plan {a.horizon} periods within {a.limit} N m:")
    for name, r in res.items():
        print(f"  {name:8s} success {r['success_rate']:.0f} %  MAE {fmt(r['mae'])}  STD {fmt(r['std'])}")
    print(f"  paper RL success {paper[0]:.0f} %  MAE {fmt(paper[1])}  STD {fmt(paper[2])}")
    sat = np.mean([r["saturated_fraction"] for r in rows])
    print(f"  plan torques saturated {100 * sat:.0f} % of the time; wall {time.perf_counter() - t0:.0f} s")
    if a.json:
        summary = {k: {kk: vv for kk, vv in v.items()} for k, v in res.items()}
        Path(a.json).write_text(
            json.dumps(
                {
                    "level": a.level,
                    "trials": a.trials,
                    "seed": a.seed,
                    "model": a.model,
                    "horizon": a.horizon,
                    "iterations": a.iterations,
                    "limit_Nm": a.limit,
                    "handover_s": a.handover,
                    "start": a.start,
                    "metrics": summary,
                    "paper_rl": paper,
                    "wall_s": time.perf_counter() - t0,
                    "per_trial": rows,
                },
                indent=1,
            )
        )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
