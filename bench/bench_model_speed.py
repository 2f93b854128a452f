"""Physics steps/s of the full roller-level robot vs the same robot with smooth wheels (one core).

Usage: python bench/bench_model_speed.py [--seconds 5] [--repeat 3]
Protocol (model_gen.robot.measure_speed): the paper's solver settings (dt 2 ms,
elliptic cone, impratio 10, Newton, noslip 1), small random wheel torques
(+-0.2 N m changed at 100 Hz), the settled state restored every 0.5 s so the
unbalanced robot stays on its ball; wall time of mj_step only, single thread.
Target: >= 9x real time = 4500 steps/s.
"""

from __future__ import annotations

import argparse
import os
import platform

import mujoco

from model_gen import RobotParams, build_robot_spec, measure_speed


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seconds", type=float, default=5.0, help="simulated seconds per measurement")
    ap.add_argument("--repeat", type=int, default=3, help="repetitions (the best is reported)")
    args = ap.parse_args()
    p = RobotParams()
    variants = {
        "rollers (36 roller hinges, ellipsoids)": build_robot_spec(p).compile(),
        "rollers, virtual ball joint": build_robot_spec(p, virtual_joint=True).compile(),
        "smooth wheels (no rollers)": build_robot_spec(p, smooth_wheels=True).compile(),
    }
    print(f"mujoco {mujoco.__version__}, python {platform.python_version()}, load {os.getloadavg()}")
    res = {}
    for name, m in variants.items():
        runs = [measure_speed(m, seconds=args.seconds, seed=i) for i in range(args.repeat)]
        best = max(runs, key=lambda r: r["steps_per_s"])
        res[name] = best
        print(
            f"{name:<42} nv {m.nv:3d}: {best['steps_per_s']:8.0f} steps/s  {best['realtime_factor']:5.1f}x real time  "
            f"{best['mean_contacts']:.1f} contacts  (runs: " + ", ".join(f"{r['steps_per_s']:.0f}" for r in runs) + ")"
        )
    full = res["rollers (36 roller hinges, ellipsoids)"]["steps_per_s"]
    smooth = res["smooth wheels (no rollers)"]["steps_per_s"]
    print(
        f"ratio smooth/rollers: {smooth / full:.2f}; rollers target 4500 steps/s (9x): "
        f"{'met' if full >= 4500 else 'NOT met'}"
    )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
