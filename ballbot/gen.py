"""``ballbot gen``: generate the roller-level robot or bench-rig MJCF, optionally from fit reports.

The robot parameters and the bench rig the options describe are :mod:`model_gen.gen_options`'s; the model is
:func:`model_gen.identified.generate`'s, the twin :func:`rl.twin.mjcf.write_twin_mjcf`'s and the check
:func:`rl.benchmark.robot_check.check_robot`'s.
"""

from __future__ import annotations

import argparse
import sys

from ballbot.paths import distinct_outputs, output_file
from model_gen.gen_options import bench_rig, robot_params
from model_gen.params import ModelGenError
from sysid.output import write_atomic


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument(
        "--fit",
        action="append",
        default=[],
        metavar="FIT.json",
        help="fit report (ballbot fit --json); one for every wheel, or three for wheel_0..2",
    )
    kind = parser.add_mutually_exclusive_group()
    kind.add_argument("--robot", dest="kind", action="store_const", const="robot", help="full robot (default)")
    kind.add_argument("--bench", dest="kind", action="store_const", const="bench", help="one motor + wheel on a stand")
    parser.set_defaults(kind="robot")
    parser.add_argument(
        "--virtual-joint", action="store_true", help="low-damped ball joint between torso and ball (training only)"
    )
    parser.add_argument("--out", metavar="MODEL.xml", help="MJCF file to write (required unless --check)")
    parser.add_argument(
        "--check",
        action="store_true",
        help="check the robot: it settles held upright, the wheel-ball and ball-floor normal forces carry its "
        "weight, the LQR around upright is controllable and balances it for 3 s; one line per result, exit 2 "
        "naming what fails (without --out the model is built in a temporary folder)",
    )
    parser.add_argument(
        "--robot-config",
        metavar="FILE",
        help="robot description (TOML or JSON; e.g. data/robots/small_ballbot.toml) instead of the asRoBallet "
        "defaults; --set applies on top (docs/model-gen.md, 'Describing another robot')",
    )
    parser.add_argument(
        "--set",
        action="append",
        default=[],
        metavar="GROUP.FIELD=VALUE",
        help="override a parameter, e.g. --set wheel.n_rollers=8 --set ball.radius=0.12 (SI units)",
    )
    parser.add_argument(
        "--primitive",
        choices=("ellipsoid", "capsule", "sphere"),
        default="ellipsoid",
        help="roller collision primitive (default ellipsoid; see docs/model-gen.md)",
    )
    parser.add_argument("--no-tune", action="store_true", help="keep MuJoCo's default frictionloss softness")
    parser.add_argument(
        "--speed-seconds",
        type=float,
        default=1.0,
        help="simulated seconds used to measure physics steps/s (0 skips it)",
    )
    parser.add_argument("--json", metavar="INFO.json", help="also write the size/speed/provenance info as JSON")
    parser.add_argument(
        "--twin-effect",
        action="append",
        default=[],
        metavar="NAME=VALUE",
        help="write the emulated robot twin with this concealed physics instead (repeatable; the names of "
        "ballbot log --twin-effect; a latency as the wheel actuators' delay, an IMU tilt as the imu site's "
        "rotation): the model ballbot eval --model runs trials on",
    )
    rig = parser.add_argument_group("bench rig (--bench only; docs/model-gen.md)")
    rig.add_argument("--rig", choices=("wheel", "pendulum"), help="what the motor drives (default wheel)")
    rig.add_argument("--rig-mass", type=float, metavar="KG", help="pendulum point mass [kg]")
    rig.add_argument("--rig-length", type=float, metavar="M", help="pendulum axis-to-mass length [m]")
    rig.add_argument("--rig-arm-mass", type=float, metavar="KG", help="mass of the uniform rod [kg] (default 0)")
    rig.add_argument("--rig-arm-inertia", type=float, metavar="KG_M2", help="bracket inertia about the axis [kg m^2]")
    rig.add_argument("--rig-added-inertia", type=float, metavar="KG_M2", help="known inertia on the axis [kg m^2]")
    rig.add_argument(
        "--rig-from", metavar="RECORDING", help="take the rig from a recording's metadata (e.g. a BAM JSON servo log)"
    )


def _write_twin(args: argparse.Namespace) -> int:
    """The emulated robot twin's MJCF (rl.twin.twin_benchmark_spec), its concealed physics in the provenance."""
    from rl.twin.mjcf import write_twin_mjcf

    clash = [
        o
        for o, on in (("--fit", args.fit), ("--bench", args.kind == "bench"), ("--virtual-joint", args.virtual_joint))
        if on
    ]
    if clash:
        raise ModelGenError(
            f"--twin-effect writes the free-ball robot twin; it does not combine with {', '.join(clash)}"
        )
    params, config = robot_params(args.robot_config, args.set)
    print(write_twin_mjcf(args.out, params, args.twin_effect, config))
    return 0


def run(args: argparse.Namespace) -> int:
    if args.out is None and not args.check:
        raise ModelGenError("--out MODEL.xml is required (or --check to check the robot without writing it)")
    if args.check:
        return _run_checked(args)
    return _generate(args)


def _run_checked(args: argparse.Namespace) -> int:
    """``--check``: generate (into a temporary folder without --out), then check the written robot model."""
    import tempfile
    from pathlib import Path

    import mujoco

    clash = [
        o
        for o, on in (
            ("--bench", args.kind == "bench"),
            ("--virtual-joint", args.virtual_joint),
            ("--twin-effect", args.twin_effect),
        )
        if on
    ]
    if clash:
        raise ModelGenError(f"--check checks the free-ball robot; it does not combine with {', '.join(clash)}")
    from rl.benchmark.robot_check import check_robot, format_check

    with tempfile.TemporaryDirectory(prefix="ballbot_check_") as tmp:
        written = args.out is not None
        if not written:
            args.out = str(Path(tmp) / "robot.xml")
            args.speed_seconds = 0.0
        _generate(args, summary=written)
        items = check_robot(mujoco.MjModel.from_xml_path(args.out))
    lines = format_check(items)
    print("\n".join(lines[:-1]))
    ok = all(it.ok for it in items)
    print(lines[-1], file=sys.stdout if ok else sys.stderr)
    return 0 if ok else 2


def _generate(args: argparse.Namespace, summary: bool = True) -> int:
    """Write the model of ``args`` to ``--out`` (and ``--json``); print its summary when ``summary``."""
    from model_gen.identified import generate, info_json
    from model_gen.summary import add_robot_config, summary_lines

    output_file(args.out, "--out")
    output_file(args.json, "--json")
    distinct_outputs(
        (("--out", args.out), ("--json", args.json)),
        (("--fit report", args.fit), ("--robot-config", args.robot_config), ("--rig-from recording", args.rig_from)),
    )
    rig = bench_rig(vars(args))
    if args.twin_effect:
        return _write_twin(args)
    params, config = robot_params(args.robot_config, args.set)
    if args.fit and params.wheel_drive is not None:
        raise ModelGenError(
            '--fit with wheel_motor.input = "duty": the description already gives the wheel drive; put the fit '
            "report's kt, R, J, Dv and Dc into its wheel_motor keys (docs/model-gen.md, 'Duty-driven geared DC wheels')"
        )
    path, info = generate(
        args.fit or None,
        kind=args.kind,
        virtual_joint=args.virtual_joint,
        out=args.out,
        params=params,
        primitive=args.primitive,
        speed_seconds=args.speed_seconds,
        tune=not args.no_tune,
        rig=rig,
    )
    if config:
        info = add_robot_config(path, info, config.provenance())
    if summary:
        print("\n".join(summary_lines(path, info, rig, config)))
    if args.json:
        write_atomic(args.json, info_json(info) + "\n")
    return 0
