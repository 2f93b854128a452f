"""How the robot's rolling velocity responds with zero wheel torque, by speed: the simulation of the
LQR's design model against its linearization at rest (rl.control.linearize).

    python scripts/rolling_decay.py [--model MODEL.xml] [--periods 1 5] [--speeds 1e-3 1e-2 0.1 0.5]

For each speed v the robot starts upright, rolling at v along x (ball and torso together, wheels and
rollers matching the contacts), and runs with zero torque; printed is the ball velocity and the torso
pitch rate after N control periods, each less the same run from rest (which removes the drift away
from an upright that is not the balance tilt) and divided by v. The linearization's prediction is the
same ratio from A^N (it does not depend on v).
"""

from __future__ import annotations

import argparse
import dataclasses
import sys
from pathlib import Path

import mujoco
import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from model_gen.index import RobotIndex  # noqa: E402
from rl.benchmark.trials import make_trials, reset_trial  # noqa: E402
from rl.control.linearize import REDUCED_STATE, linearize, reduced_state  # noqa: E402
from rl.control.lqr import design_model  # noqa: E402
from rl.tasks import CONTROL_DT  # noqa: E402

VX, WY = REDUCED_STATE.index("vx"), REDUCED_STATE.index("wy")


def rolled(m: mujoco.MjModel, idx: RobotIndex, v: float, periods: int) -> np.ndarray:
    """Reduced state after ``periods`` control periods of zero torque from rolling at v [m/s] along x."""
    spec = dataclasses.replace(make_trials("velocity", 1, 1, 0, m)[0], v=(v, 0.0), w=(0.0, 0.0, 0.0), yaw=0.0)
    spec = dataclasses.replace(spec, roll=0.0, pitch=0.0)
    d = reset_trial(m, spec, idx)
    for _ in range(int(round(periods * CONTROL_DT / m.opt.timestep))):
        mujoco.mj_step(m, d)
    return reduced_state(m, d, idx)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--model", default=str(ROOT / "data/policies/velocity/eval_model.xml"))
    ap.add_argument("--periods", type=int, nargs="+", default=[1, 5])
    ap.add_argument("--speeds", type=float, nargs="+", default=[1e-3, 1e-2, 0.1, 0.5])
    ap.add_argument(
        "--rolling", type=float, default=0.3, help="also linearize at this rolling speed [m/s], six directions"
    )
    a = ap.parse_args(argv)
    m = design_model(mujoco.MjModel.from_xml_path(a.model), a.model)
    idx = RobotIndex.from_model(m).require_free_ball()
    A = linearize(m).A
    print("periods  speed [m/s]  vx(t)/v  wy(t)/v [rad/m]   (simulation of the design model; linearization at rest)")
    for n in a.periods:
        An = np.linalg.matrix_power(A, n)
        rest = rolled(m, idx, 0.0, n)
        for v in a.speeds:
            z = (rolled(m, idx, v, n) - rest) / v
            print(f"{n:7d}  {v:11.3g}  {z[VX]:7.3f}  {z[WY]:7.3f}")
        print(f"{n:7d}  {'linear':>11s}  {An[VX, VX]:7.3f}  {An[WY, VX]:7.3f}")
    if a.rolling > 0:
        vx = []
        for ang in np.linspace(0.0, 2 * np.pi, 6, endpoint=False):
            spec = dataclasses.replace(make_trials("velocity", 1, 1, 0, m)[0], w=(0.0, 0.0, 0.0), yaw=0.0)
            v = (a.rolling * np.cos(ang), a.rolling * np.sin(ang))
            d0 = reset_trial(m, dataclasses.replace(spec, v=v, roll=0.0, pitch=0.0), idx)
            Ar = linearize(m, d0, check=False).A
            vx.append(0.5 * (Ar[VX, VX] + Ar[VX + 1, VX + 1]))
        rest = 0.5 * (A[VX, VX] + A[VX + 1, VX + 1])
        print(f"linearized rolling at {a.rolling} m/s (six directions): vx, vy per period {np.mean(vx):.3f}")
        print(f"linearized at rest: {rest:.3f}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
