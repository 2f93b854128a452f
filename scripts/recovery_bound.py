"""The clairvoyant bound of the velocity-tracking benchmark: the smallest tracking error the reduced
linear model admits from each trial's true initial state, with every wheel torque within the teacher's
limit and the tilt within the benchmark's 20 deg (rl.control.mpc.clairvoyant_bound).

    python scripts/recovery_bound.py [--level 1] [--trials 50] [--seed 0] [--model MODEL.xml] [--limit 2.2]
        [--zeros-only]

Prints the bound's MAE and STD per axis (cm/s, cm/s, 1e-2 rad/s), pooled over the trials as the
benchmark pools them, next to the paper's RL row; --json writes the per-trial values. Also the
limit that the reduced model's right-half-plane zeros set with any torque (rl.control.mpc.step_tracking_limit
of each trial's initial velocity error, pooled as an RMS over the trial's 10 s, as if each trial were a
step from steady rolling); --zeros-only prints just that.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import math
import sys
import time
from pathlib import Path

import mujoco
import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from model_gen.index import RobotIndex  # noqa: E402
from rl.benchmark.evaluate import PAPER, teacher_factory  # noqa: E402
from rl.benchmark.metrics import VEL_SCALE  # noqa: E402
from rl.benchmark.trials import calibrate, make_trials, observe, reset_trial  # noqa: E402
from rl.control import mpc  # noqa: E402
from rl.control.lqr import LQRError, design, teacher_q  # noqa: E402
from rl.tasks import TILT_LIMIT  # noqa: E402

DEFAULT_MODEL = ROOT / "data/policies/velocity/eval_model.xml"


def initial_state(m: mujoco.MjModel, spec, teacher) -> np.ndarray:
    """The trial's initial tracking state (TRACKING_STATE) as the teacher estimates it without sensor noise."""
    spec = dataclasses.replace(spec, gyro_noise=0.0)
    idx = RobotIndex.from_model(m).require_free_ball()
    d = reset_trial(m, spec, idx)
    teacher.reset(spec, calibrate(m, d, idx))
    obs = observe(m, d, idx, spec, np.random.default_rng(0), np.zeros(3))
    return teacher.state(obs, limit=False)[list(mpc.TRACKING_INDEX)]


def zero_limit_rms(A: np.ndarray, B: np.ndarray, dt: float, errors0: list, duration: float) -> dict:
    """Per axis, the RMS over ``duration`` [s] and all trials that the right-half-plane zeros of (A, B) allow
    at best with any torque if each trial were a step of its initial error (vx, vy [m/s], wz [rad/s]) from
    steady rolling (an equilibrium of the model, leaning as needed): rl.control.mpc.step_tracking_limit with
    the zeros whose output direction is that axis. The trials start upright instead, which the limit leaves out."""
    zeros, directions = mpc.rhp_zeros(A, B, dt)
    per_axis = np.zeros(3)
    for e0 in errors0:
        for ax in range(3):
            step = np.zeros(3)
            step[ax] = e0[ax]
            per_axis[ax] += mpc.step_tracking_limit(step, zeros, directions)
    rms = np.sqrt(per_axis / (len(errors0) * duration)) * VEL_SCALE
    return {"zeros_rad_s": zeros.tolist(), "directions": np.abs(directions).tolist(), "rms": rms.tolist()}


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--level", type=int, default=1, choices=(1, 2, 3, 4))
    ap.add_argument("--trials", type=int, default=50)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--model", default=str(DEFAULT_MODEL))
    ap.add_argument("--limit", type=float, default=None, help="wheel torque limit [N m] (default: the teacher's)")
    ap.add_argument("--json", default=None)
    ap.add_argument("--zeros-only", action="store_true", help="only the limit of the right-half-plane zeros")
    a = ap.parse_args(argv)
    t0 = time.perf_counter()
    m = mujoco.MjModel.from_xml_path(a.model)
    fac = teacher_factory(m, "velocity", model_path=a.model)
    teacher = fac(m)
    limit = a.limit or teacher.torque_limit
    d = design(m, q=teacher_q("velocity"), source=a.model)
    A, B = mpc.tracking_model(d.A, d.B)
    iv = [mpc.TRACKING_STATE.index(n) for n in ("vx", "vy", "wz")]
    specs = make_trials("velocity", a.level, a.trials, a.seed, m)
    z0s = [initial_state(m, spec, teacher) for spec in specs]
    zero_limit = zero_limit_rms(A, B, d.dt, [z[iv] for z in z0s], specs[0].horizon * d.dt)
    print(
        f"right-half-plane zeros {' '.join(f'{z:.2f}' for z in zero_limit['zeros_rad_s'])} rad/s: with any torque"
        f" RMS >= {' '.join(f'{x:.1f}' for x in zero_limit['rms'])} (vx vy [cm/s], wz [1e-2 rad/s];"
        " each trial a step from steady rolling)"
    )
    if a.zeros_only:
        return 0
    errors, rows, infeasible = [], [], []
    for spec, z0 in zip(specs, z0s):
        try:
            z, u = mpc.clairvoyant_bound(A, B, z0, spec.horizon, limit, TILT_LIMIT)
        except LQRError:  # no torque sequence of the reduced model keeps this trial within the limits
            infeasible.append({"trial": spec.trial, "z0": z0.tolist()})
            continue
        e = z[:, iv] * VEL_SCALE
        errors.append(e)
        rows.append(
            {
                "trial": spec.trial,
                "z0": z0.tolist(),
                "rms": np.sqrt((e**2).mean(0)).tolist(),
                "max_tilt_deg": float(np.degrees(np.abs(z[:300, :2]).max())),
                "max_torque_after_plan_Nm": float(np.abs(u[300:]).max()) if len(u) > 300 else 0.0,
            }
        )
    if not errors:
        print("no trial has a recovery within the limits in the reduced model", file=sys.stderr)
        return 1
    e = np.concatenate(errors)
    out = {
        "level": a.level,
        "trials": a.trials,
        "seed": a.seed,
        "model": str(Path(a.model).resolve().relative_to(ROOT))
        if Path(a.model).resolve().is_relative_to(ROOT)
        else a.model,
        "torque_limit_Nm": limit,
        "tilt_limit_deg": math.degrees(TILT_LIMIT),
        "mae": np.abs(e).mean(0).tolist(),
        "std": e.std(0).tolist(),
        "mean": e.mean(0).tolist(),
        "wall_s": time.perf_counter() - t0,
        "per_trial": rows,
        "infeasible": infeasible,
        "zero_limit": zero_limit,
    }
    paper = PAPER["rl"][a.level]["velocity"]
    fmt = lambda v: " ".join(f"{x:.1f}" for x in v)  # noqa: E731
    print(f"clairvoyant bound, level {a.level}, {a.trials} trials, seed {a.seed}, limit {limit:.2f} N m:")
    print(f"  MAE {fmt(out['mae'])}  STD {fmt(out['std'])}  (vx vy [cm/s], wz [1e-2 rad/s])")
    if infeasible:
        print(
            f"  over the {len(rows)} trials with a feasible recovery; infeasible in the reduced model: "
            + ", ".join(str(r["trial"]) for r in infeasible)
        )
    print(f"  paper RL: MAE {fmt(paper[1])}  STD {fmt(paper[2])}")
    print(f"  largest planned tilt {max(r['max_tilt_deg'] for r in rows):.1f} deg; wall {out['wall_s']:.1f} s")
    if a.json:
        Path(a.json).write_text(json.dumps(out, indent=1))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
