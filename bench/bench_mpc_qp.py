"""Recovery MPC: the move-blocked QP against a free torque every period, in one process.

    python bench/bench_mpc_qp.py [--solves 50] [--model MODEL.xml]

Solves the controller's QP (the teacher's cost, 0.6 s horizon, 1.8 N m) from a saturating initial
state (0.4 / -0.3 m/s velocity error, a small tilt) with the default move blocks and with a free move
per period, and prints the time per solve, the ratio, and how much more the blocked plan costs.
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import mujoco
import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from rl.control import mpc  # noqa: E402
from rl.control.lqr import design, teacher_q  # noqa: E402


def per_solve(qp: mpc.RecoveryQP, z0: np.ndarray, n: int) -> tuple[float, np.ndarray]:
    qp.solve(z0)  # builds the solver
    t = time.perf_counter()
    for k in range(n):
        u = qp.solve(z0 * (1.0 + 0.01 * k))
    return (time.perf_counter() - t) / n, u


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--solves", type=int, default=50)
    ap.add_argument("--model", default=str(ROOT / "data/policies/velocity/eval_model.xml"))
    a = ap.parse_args(argv)
    m = mujoco.MjModel.from_xml_path(a.model)
    d = design(m, q=teacher_q("velocity"), source=a.model)
    A, B = mpc.tracking_model(d.A, d.B)
    Q, R = np.diag(np.diag(d.Q)[list(mpc.TRACKING_INDEX)]), np.diag(np.diag(d.R))
    z0 = np.array([0.05, -0.03, 0.4, -0.3, 0.05, 0.0, 0.1])
    horizon = sum(mpc.DEFAULT_BLOCKS)
    free = mpc.RecoveryQP(A, B, Q, R, horizon, mpc.DEFAULT_PLAN_LIMIT)
    blocked = mpc.RecoveryQP(A, B, Q, R, horizon, mpc.DEFAULT_PLAN_LIMIT, blocks=mpc.DEFAULT_BLOCKS)
    t_free, u_free = per_solve(free, z0, a.solves)
    t_blocked, u_blocked = per_solve(blocked, z0, a.solves)
    z_last = z0 * (1.0 + 0.01 * (a.solves - 1))
    extra = free.cost(z_last, u_blocked) / free.cost(z_last, u_free) - 1.0
    print(f"free moves ({3 * horizon} values): {t_free * 1e3:.2f} ms per solve")
    print(f"blocked {mpc.DEFAULT_BLOCKS} ({3 * len(mpc.DEFAULT_BLOCKS)} values): {t_blocked * 1e3:.2f} ms per solve")
    print(f"ratio free / blocked: {t_free / t_blocked:.1f}x; the blocked plan costs {100 * extra:.2f} % more")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
