"""Validation runs of the warm-start teacher with changed options (how rl.lqr's teacher settings were chosen).

    python scripts/teacher_sweep.py TASK LEVEL '{"saturation": "clip", "torque_limit": 2.5}' \
        [--q wz=150] [--trials 20] [--seed 1] [--model data/policies/velocity/eval_model.xml]

Runs ``rl.benchmark.teacher_factory`` with the given LQRController fields replaced, on validation
seed 1 by default (the reported evaluation uses seed 0), and prints the cell's metrics and every
failed trial (trial, steps survived, initial roll and pitch [deg], initial velocity [m/s]).
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import sys
import time

import mujoco
import numpy as np

from rl.benchmark.evaluate import run_trials, teacher_factory
from rl.benchmark.metrics import task_metrics
from rl.benchmark.trials import make_trials
from rl.tasks import VELOCITY_RESETS
from tribology.errors import BallbotError


def main() -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("task", choices=("velocity", "station"))
    p.add_argument("level", type=int, choices=(1, 2, 3, 4))
    p.add_argument("options", nargs="?", default="{}", help="JSON object of LQRController fields to replace")
    p.add_argument("--q", default=None, help="teacher Q overrides (default rl.lqr.teacher_q(TASK))")
    p.add_argument("--trials", type=int, default=20)
    p.add_argument("--seed", type=int, default=1)
    p.add_argument("--workers", type=int, default=2)
    p.add_argument("--model", default="data/policies/velocity/eval_model.xml")
    p.add_argument("--velocity-reset", default="rolling", choices=VELOCITY_RESETS)
    a = p.parse_args()
    try:
        opts = json.loads(a.options)
        assert isinstance(opts, dict)
    except (json.JSONDecodeError, AssertionError):
        print(f"options must be a JSON object, got {a.options!r}", file=sys.stderr)
        return 2
    if a.trials < 1:
        print(f"--trials must be at least 1 (got {a.trials})", file=sys.stderr)
        return 2
    m = mujoco.MjModel.from_xml_path(a.model)
    fac = teacher_factory(m, a.task, a.q, model_path=a.model)
    fac = dataclasses.replace(fac, options=tuple({**dict(fac.options), **opts}.items()))
    try:
        fac(m)  # unknown or bad LQRController fields fail here, in one line
    except (TypeError, BallbotError) as exc:
        print(f"options {a.options}: {exc}", file=sys.stderr)
        return 2
    t0 = time.perf_counter()
    res = run_trials(
        a.model,
        make_trials(a.task, a.level, a.trials, a.seed, m, velocity_reset=a.velocity_reset),
        fac,
        a.workers,
        False,
        desc="",
    )
    met = task_metrics(a.task, res)
    keys = ("success_rate", "mae", "std", "range_cm", "speed_cm_s", "final_error_cm")
    show = {k: (np.round(met[k], 2).tolist() if met.get(k) is not None else None) for k in keys if k in met}
    print(f"{a.task} L{a.level} q={a.q or 'teacher_q'} {json.dumps(opts)}: {show} ({time.perf_counter() - t0:.0f} s)")
    for r in res:
        if not r.success:
            print(
                f"  failed trial {r.spec.trial}: {r.steps} steps, "
                f"tilt {np.degrees([r.spec.roll, r.spec.pitch]).round(1)} "
                f"deg, v {np.round(r.spec.v, 2)} m/s"
            )
    return 0


if __name__ == "__main__":
    sys.exit(main())
