"""``ballbot gen``: generate the roller-level robot or bench-rig MJCF, optionally from fit reports."""

from __future__ import annotations

import argparse
import json
from pathlib import Path

from ballbot.paths import output_file
from model_gen.params import ModelGenError, RobotParams, with_overrides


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
    parser.add_argument("--out", required=True, metavar="MODEL.xml", help="MJCF file to write")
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


def _overrides(items: list[str]) -> dict[str, object]:
    out: dict[str, object] = {}
    for item in items:
        key, sep, value = item.partition("=")
        if not sep:
            raise ModelGenError(f"--set {item!r} must look like group.field=value")
        try:
            out[key.strip()] = json.loads(value)
        except json.JSONDecodeError:
            out[key.strip()] = value
    return out


def run(args: argparse.Namespace) -> int:
    from model_gen.identified import generate

    output_file(args.out, "--out")
    output_file(args.json, "--json")
    try:
        params = with_overrides(RobotParams(), _overrides(args.set)) if args.set else RobotParams()
    except (TypeError, ValueError) as exc:
        raise ModelGenError(f"--set: {exc}") from None
    path, info = generate(
        args.fit or None,
        kind=args.kind,
        virtual_joint=args.virtual_joint,
        out=args.out,
        params=params,
        primitive=args.primitive,
        speed_seconds=args.speed_seconds,
        tune=not args.no_tune,
    )
    print(
        f"wrote {path} ({info['kind']}): nq {info['nq']}, nv {info['nv']}, nu {info['nu']}, "
        f"{info['n_bodies']} bodies, {info['n_hinges']} hinge joints, mass {info['mass']:.3f} kg"
    )
    if "steps_per_s" in info:
        print(
            f"  speed: {info['steps_per_s']:.0f} physics steps/s on one core "
            f"({info['realtime_factor']:.1f}x real time, {info['mean_contacts']:.1f} contacts on average)"
        )
    for joint, e in info.get("identified", {}).get("wheels", {}).items():
        v, t = e["values"], e.get("friction_softness")
        line = (
            f"  {joint}: J {v['J']:.4g} kg m^2, Dc {v['Dc']:.4g} N m, Dv {v['Dv']:.4g} N m s/rad (motor {e['motor']})"
        )
        if t:
            line += (
                f"; frictionloss softness solref {t['solreffriction']} solimp {t['solimpfriction'][:2]}: "
                f"creep {t['creep']:.2g} rad/s (limit {t['creep_limit']:.2g}), breakaway "
                f"{t['breakaway_pos'] if t['breakaway_pos'] is None else round(t['breakaway_pos'], 4)} N m "
                f"(fit {t['breakaway_target']:.4f})" + ("" if t["ok"] else "  WARNING: targets not met")
            )
        print(line)
    print(f"  view: python -m mujoco.viewer --mjcf {path}")
    if args.json:
        from model_gen.identified import info_json

        Path(args.json).parent.mkdir(parents=True, exist_ok=True)
        Path(args.json).write_text(info_json(info) + "\n")
    return 0
