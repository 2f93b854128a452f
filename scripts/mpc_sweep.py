"""One validation cell of the recovery MPC with other settings (rl.benchmark.evaluate.mpc_factory).

    python scripts/mpc_sweep.py LEVEL 'OPTIONS_JSON' [--trials 20] [--seed 1] [--model MODEL.xml]

OPTIONS_JSON keys: ``plan_limit`` [N m], ``torque_weight`` (R per wheel), ``state_weights`` (7 raw
weights on roll, pitch, vx, vy, wx, wy, wz; default the teacher's), ``velocity_scale`` /
``tilt_scale`` / ``rate_scale`` / ``yaw_scale`` (factors on the teacher's weights), ``blocks``.
``'{"teacher": true}'`` runs the LQR teacher instead. Prints success, MAE, STD and the settled STD.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import mujoco
import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from rl.benchmark.evaluate import evaluate, mpc_factory, teacher_factory  # noqa: E402
from rl.control import mpc  # noqa: E402
from rl.control.lqr import design, teacher_q  # noqa: E402

SCALES = {"tilt_scale": (0, 1), "velocity_scale": (2, 3), "rate_scale": (4, 5), "yaw_scale": (6,)}


def factory(m: mujoco.MjModel, model: str, options: dict):
    if options.pop("teacher", False):
        return teacher_factory(m, "velocity", model_path=model)
    scales = {k: options.pop(k) for k in list(options) if k in SCALES}
    if scales:
        q = np.diag(design(m, q=teacher_q("velocity"), source=model).Q)[list(mpc.TRACKING_INDEX)]
        for k, f in scales.items():
            q[list(SCALES[k])] *= f
        options["state_weights"] = tuple(q)
    return mpc_factory(m, "velocity", model, **options)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("level", type=int, choices=(1, 2, 3, 4))
    ap.add_argument("options", nargs="?", default="{}")
    ap.add_argument("--trials", type=int, default=20)
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument("--model", default=str(ROOT / "data/policies/velocity/eval_model.xml"))
    a = ap.parse_args(argv)
    m = mujoco.MjModel.from_xml_path(a.model)
    fac = factory(m, a.model, json.loads(a.options))
    table = evaluate(a.model, fac, ["velocity"], [a.level], a.trials, a.seed, None, progress=False)
    c = table["cells"][f"velocity/{a.level}"]
    r = lambda k: " ".join(f"{x:.2f}" for x in c.get(k, []))  # noqa: E731
    print(f"{a.options} level {a.level}: success {c['success_rate']:.0f} %, MAE {r('mae')}, STD {r('std')}, ")
    print(f"  STD from 1 s {r('std_settled')} ({a.trials} trials, seed {a.seed}, {c['wall_s']:.1f} s)")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
