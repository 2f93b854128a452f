"""Where the velocity-tracking STD comes from: the recovery from the reset (docs/results.md, "Not matched").

    python scripts/transient_analysis.py [CONTROLLER] [--level 1] [--trials 12] [--seed 1]

CONTROLLER is lqr-teacher (default) or a policy directory. Runs the benchmark trials of the
level on data/policies/velocity/eval_model.xml and prints the share of the summed squared vx, vy
tracking error in the first 0.05-2 s, the mean error norm at a few times after the reset, and the
share of the first 0.5 s in which a wheel torque is within 1 % of its largest value in the trials.
"""

from __future__ import annotations

import argparse
import sys

import mujoco
import numpy as np

from rl.benchmark.evaluate import teacher_factory
from rl.benchmark.metrics import tracking_errors
from rl.benchmark.trials import make_trials, run_trial
from rl.policy.loading import controller_factory
from tribology.errors import BallbotError


def main() -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("controller", nargs="?", default="lqr-teacher")
    p.add_argument("--level", type=int, default=1, choices=(1, 2, 3, 4))
    p.add_argument("--trials", type=int, default=12)
    p.add_argument("--seed", type=int, default=1)
    p.add_argument("--model", default="data/policies/velocity/eval_model.xml")
    p.add_argument("--q", default=None, help="teacher state weights, e.g. wz=150 (default: rl.control.lqr.teacher_q)")
    a = p.parse_args()
    if a.trials < 1:
        print("transient_analysis.py: --trials must be at least 1", file=sys.stderr)
        return 2
    try:
        m = mujoco.MjModel.from_xml_path(a.model)
        c = (
            teacher_factory(m, "velocity", a.q, model_path=a.model)(m)
            if a.controller == "lqr-teacher"
            else controller_factory(a.controller, "velocity", m)(m)
        )
    except (BallbotError, ValueError) as exc:  # a missing or wrong policy directory, an unloadable model
        print(f"transient_analysis.py: {str(exc).splitlines()[0]}", file=sys.stderr)
        return 2
    sq, n, results = np.zeros(1000), np.zeros(1000), []
    for spec in make_trials("velocity", a.level, a.trials, a.seed, m):
        r = run_trial(m, spec, c)
        if not r.success:
            continue
        e = tracking_errors(r.v_body, r.wz_body, spec.command)[:, :2]
        sq[: len(e)] += (e**2).sum(1)
        n[: len(e)] += 1
        results.append(r)
    if not results:
        print("transient_analysis.py: no successful trial", file=sys.stderr)
        return 1
    cum = np.cumsum(sq) / sq.sum()
    print(f"{a.controller}, level {a.level}, {len(results)} of {a.trials} trials successful, seed {a.seed}")
    for k in (5, 10, 20, 30, 50, 100, 200):
        print(f"  first {k / 100:.2f} s: {100 * cum[k - 1]:.0f} % of the summed squared vx, vy error")
    print(
        "  mean |(ex, ey)| [cm/s] at 0.01 / 0.1 / 0.2 / 0.3 / 0.5 s:",
        " / ".join(f"{np.sqrt(sq[k] / n[k]):.1f}" for k in (0, 9, 19, 29, 49)),
    )
    tmax = max(float(np.abs(r.torque).max()) for r in results)
    share = [float((np.abs(r.torque[:50]) > 0.99 * tmax).any(1).mean()) for r in results]
    print(
        f"  largest wheel torque {tmax:.2f} N m; share of the first 0.5 s at it, per trial:",
        " ".join(f"{x:.2f}" for x in share),
    )
    return 0


if __name__ == "__main__":
    sys.exit(main())
