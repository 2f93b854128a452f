"""``ballbot eval``: the paper's benchmark protocol on the LQR baseline or a trained policy.

The controller a name stands for is :mod:`rl.policy.controllers`'s; the trials and tables
:mod:`rl.benchmark.evaluate`'s.
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path

from ballbot.paths import distinct_outputs, output_file
from rl.policy.controllers import MODEL_CONTROLLERS, choose_controller, known_model_path, load_model
from rl.tasks import LEVELS, TASKS, VELOCITY_RESETS
from tribology.errors import BallbotError


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument(
        "--controller",
        required=True,
        metavar="lqr|lqr-teacher|mpc|PATH_TO_POLICY",
        help="'lqr' for the fixed-gain baseline, 'lqr-teacher' for the memoryless LQR that "
        "ballbot train --warm-start imitates, 'mpc' for the teacher's state and cost with a torque-limited "
        "receding-horizon plan (velocity tracking), or the path of a trained policy",
    )
    p.add_argument("--task", required=True, choices=TASKS)
    p.add_argument(
        "--level",
        required=True,
        type=int,
        choices=LEVELS,
        help="1 fixed arms, 2 + random ball-floor torsional friction, 3 + random initial tilt, "
        "4 random arm configurations",
    )
    p.add_argument("--trials", type=int, default=50)
    p.add_argument("--seed", type=int, default=0)
    p.add_argument(
        "--velocity-reset",
        default="rolling",
        choices=VELOCITY_RESETS,
        help="initial velocities of the trials: 'rolling' (default; the training reset, ball rolling "
        "at v ~ U(-0.5, 0.5) m/s per axis, torso turning at w ~ U(-0.1, 0.1) rad/s), 'torso' (the "
        "same v, w on the torso alone, ball and wheels at rest: the public implementation's "
        "reset) or 'rest' (v = w = 0); docs/protocol.md",
    )
    p.add_argument(
        "--model",
        default=None,
        metavar="MODEL.xml",
        help="robot MJCF (default: a freshly generated robot, no fit, no virtual joint)",
    )
    p.add_argument(
        "--design-model",
        default=None,
        metavar="MODEL.xml",
        help="lqr / lqr-teacher / mpc: design the gains on this robot MJCF (e.g. the nominal or the identified model) "
        "and run the trials on --model (e.g. a twin from ballbot gen --twin-effect); default: design on --model",
    )
    p.add_argument(
        "--known-model",
        default=None,
        metavar="MODEL.xml",
        help="the robot model the controller's software knows: its x_COM observation is computed from this "
        "model's masses at the simulated joint angles (a real robot's from its CAD; on a twin with a concealed "
        "CoM the simulated one would reveal it); default: --design-model, else the policy's own model, else --model",
    )
    p.add_argument("--json", default=None, metavar="OUT", help="write the result table (and per-trial summaries)")
    p.add_argument("--markdown", default=None, metavar="OUT.md", help="write the Markdown table")
    p.add_argument("--plot", default=None, metavar="OUT.png", help="trajectory plot of the first few trials")
    p.add_argument("--workers", type=int, default=None, help="processes (default: all cores)")
    p.add_argument(
        "--q",
        default=None,
        help="LQR state weights (see ballbot lqr --help); for lqr-teacher they "
        "replace the teacher's rl.lqr.teacher_q(task)",
    )
    p.add_argument("--r", default=None, help="LQR input weights (see ballbot lqr --help)")
    p.add_argument("--no-progress", action="store_true", help="no progress bar")


def run(args: argparse.Namespace) -> int:
    from rl.benchmark.evaluate import default_model, evaluate, write_outputs

    if args.trials < 1:
        raise BallbotError(f"--trials must be at least 1 (got {args.trials})")
    outputs = (("--json", args.json), ("--markdown", args.markdown), ("--plot", args.plot))
    for option, value in outputs:
        output_file(value, option)
    inputs = (("--model", args.model), ("--design-model", args.design_model), ("--known-model", args.known_model))
    policy = args.controller if Path(args.controller).is_file() else None  # a file, not lqr/mpc/...
    distinct_outputs(outputs, (*inputs, ("--controller policy", policy)))
    if args.controller not in MODEL_CONTROLLERS and not Path(args.controller).exists():
        raise BallbotError(
            f"--controller {args.controller}: neither {', '.join(repr(c) for c in MODEL_CONTROLLERS)} "
            "nor an existing policy file"
        )
    t0 = time.perf_counter()
    model_path = default_model(args.model)
    m = load_model(model_path, "--model")
    design_path, design_m = model_path, m
    if args.design_model is not None:
        if args.controller not in MODEL_CONTROLLERS:
            raise BallbotError(
                "--design-model applies to lqr, lqr-teacher and mpc (a policy brings its own training model)"
            )
        if not Path(args.design_model).is_file():
            raise BallbotError(f"--design-model {args.design_model}: no such file")
        design_path = Path(args.design_model)
        design_m = load_model(design_path, "--design-model")
    factory, name, paper = choose_controller(args.controller, args.task, args.q, args.r, m, design_m, design_path)
    if design_path != model_path:
        name = f"{name} designed on {design_path.name}"
    known_path = known_model_path(args.known_model, args.controller, model_path, design_path, m)
    table = evaluate(
        model_path,
        factory,
        [args.task],
        [args.level],
        args.trials,
        args.seed,
        args.workers,
        progress=not args.no_progress,
        controller_name=name,
        velocity_reset=args.velocity_reset,
        known_model_path=known_path,
    )
    md = write_outputs(table, args.json, args.markdown, args.plot, paper_rows=paper)
    print(md)
    c = table["cells"][f"{args.task}/{args.level}"]
    print(
        f"{args.trials} trials, seed {args.seed}, velocity reset {args.velocity_reset}, model {model_path}"
        + (f" (gains designed on {design_path})" if design_path != model_path else "")
        + (f", x_COM from {known_path}" if known_path != model_path else "")
        + ", "
        f"wall {time.perf_counter() - t0:.1f} s "
        f"(trials {c['wall_s']:.1f} s on {table['workers']} workers)"
    )
    for w in ("json", "markdown", "plot"):
        if getattr(args, w):
            print(f"wrote {getattr(args, w)}")
    return 0
