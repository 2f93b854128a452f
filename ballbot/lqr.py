"""``ballbot lqr``: LQR gains around upright from a generated model, eigenvalues, controllability."""

from __future__ import annotations

import argparse
from pathlib import Path

from ballbot.paths import distinct_outputs, output_file
from rl.control.linearize import REDUCED_STATE
from tribology.errors import BallbotError


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument(
        "--model",
        required=True,
        metavar="MODEL.xml",
        help="generated robot MJCF (ballbot gen --robot), without the virtual joint",
    )
    p.add_argument(
        "--q",
        default=None,
        metavar="W",
        help="state weights Q (diagonal): 10 comma-separated values in the order "
        f"{','.join(REDUCED_STATE)}, or name=value overrides such as 'px=50,roll=400' "
        "(SI units; default Bryson weights, see docs/lqr.md)",
    )
    p.add_argument(
        "--r",
        default=None,
        metavar="W",
        help="input weights R (diagonal, per wheel torque [1/(N m)^2]): 3 values, one value, or "
        "wheel_0=... overrides (default 3, i.e. 1/0.577^2)",
    )
    p.add_argument("--json", default=None, metavar="OUT", help="write gains, A, B, eigenvalues and checks as JSON")


def run(args: argparse.Namespace) -> int:
    import mujoco

    from rl.control.lqr import design, format_design, write_json

    output_file(args.json, "--json")
    distinct_outputs((("--json", args.json),), (("--model", args.model),))
    path = Path(args.model)
    if not path.exists():
        raise BallbotError(f"{path}: no such model file")
    try:
        m = mujoco.MjModel.from_xml_path(str(path))
    except ValueError as exc:
        raise BallbotError(f"{path}: MuJoCo cannot load it ({str(exc).strip().splitlines()[0]})") from None
    d = design(m, q=args.q, r=args.r, model_path=str(path))
    print(format_design(d))
    if args.json:
        print(f"wrote {write_json(d, args.json)}")
    return 0
