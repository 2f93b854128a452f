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


def _add_robot_config(path: Path, info: dict, entry: dict) -> dict:
    """Put the description file (path, sha256, contents) into the written model's provenance and header comment,
    as generate() does for fit reports; returns ``info`` with the new file's sha256 and the entry."""
    import mujoco

    from model_gen.robot import PROVENANCE_TEXT, set_provenance
    from sysid.provenance import sha256_file

    spec = mujoco.MjSpec.from_file(str(path))
    prov = json.loads(spec.text(PROVENANCE_TEXT).data)
    prov["robot_config"] = entry
    set_provenance(spec, prov)
    spec.comment = f"{spec.comment}\nrobot config {entry['path']} sha256 {entry['sha256']}"
    spec.compile()
    Path(path).write_text(spec.to_xml())
    return {**info, "sha256": sha256_file(path), "robot_config": {k: v for k, v in entry.items() if k != "contents"}}


RIG_OPTIONS = {
    "rig_mass": "mass",
    "rig_length": "length",
    "rig_arm_mass": "arm_mass",
    "rig_arm_inertia": "arm_inertia",
    "rig_added_inertia": "added_inertia",
}


def _rig(args: argparse.Namespace):
    """The bench rig from --rig/--rig-* or --rig-from (None when no rig option is given)."""
    from tribology.rig import BenchRig

    given = {field: getattr(args, opt) for opt, field in RIG_OPTIONS.items() if getattr(args, opt) is not None}
    if args.rig is None and not given and not args.rig_from:
        return None
    if args.kind != "bench":
        raise ModelGenError("--rig options describe the bench rig; add --bench")
    if args.rig_from:
        if args.rig is not None or given:
            raise ModelGenError("--rig-from takes the whole rig from the recording; leave out --rig and --rig-*")
        from sysid.recording.load import load_recordings
        from sysid.recording.servo import rig_from_meta

        rec = load_recordings(args.rig_from)[0]
        return rig_from_meta(rec.meta, rec.label)
    kind = args.rig or ("pendulum" if "mass" in given or "length" in given else "wheel")
    try:
        return BenchRig(kind, **given)
    except ValueError as exc:
        raise ModelGenError(f"--rig {kind}: {exc}") from None


def _params(args: argparse.Namespace):
    """(RobotParams from --robot-config and --set, the config or None)."""
    config = None
    if args.robot_config:
        from model_gen.robot_config import read_robot_config

        config = read_robot_config(args.robot_config)
        if "]]>" in config.contents:  # the provenance is an XML CDATA section, which this would end
            raise ModelGenError(f"robot config {args.robot_config}: contains ']]>', which the model cannot store")
    base = config.params if config else RobotParams()
    try:
        return (with_overrides(base, _overrides(args.set)) if args.set else base), config
    except (TypeError, ValueError) as exc:
        raise ModelGenError(f"--set: {exc}") from None


def _write_twin(args: argparse.Namespace) -> int:
    """The emulated robot twin's MJCF (rl.twin.twin_benchmark_spec), its concealed physics in the provenance."""
    from model_gen.robot import read_provenance, set_provenance
    from rl.twin import parse_effects, twin_benchmark_spec

    clash = [
        o
        for o, on in (("--fit", args.fit), ("--bench", args.kind == "bench"), ("--virtual-joint", args.virtual_joint))
        if on
    ]
    if clash:
        raise ModelGenError(
            f"--twin-effect writes the free-ball robot twin; it does not combine with {', '.join(clash)}"
        )
    params, config = _params(args)
    effects = parse_effects(args.twin_effect)
    spec = twin_benchmark_spec(params, effects)
    m = spec.compile()
    info = {**read_provenance(m), "twin": {"effects": list(args.twin_effect), "truth": effects.truth(m)}}
    if config:
        info["robot_config"] = config.provenance()
    set_provenance(spec, info)
    Path(args.out).parent.mkdir(parents=True, exist_ok=True)
    Path(args.out).write_text(spec.to_xml())
    print(
        f"wrote {args.out} (robot twin, timestep {spec.option.timestep:g} s): concealed " + ", ".join(args.twin_effect)
    )
    return 0


def run(args: argparse.Namespace) -> int:
    from model_gen.identified import generate

    output_file(args.out, "--out")
    output_file(args.json, "--json")
    rig = _rig(args)
    if args.twin_effect:
        return _write_twin(args)
    params, config = _params(args)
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
        info = _add_robot_config(path, info, config.provenance())
    print(
        f"wrote {path} ({info['kind']}): nq {info['nq']}, nv {info['nv']}, nu {info['nu']}, "
        f"{info['n_bodies']} bodies, {info['n_hinges']} hinge joints, mass {info['mass']:.3f} kg"
    )
    if rig is not None:
        line = f"  rig {rig.kind}: adds {rig.inertia:.4g} kg m^2 about the axis"
        if rig.kind == "pendulum":
            line += f", gravity torque up to {rig.gravity_moment:.4g} N m (mass {rig.mass:g} kg at {rig.length:g} m)"
        print(line)
    if config:
        print(f"  robot config {config.path} ({config.name or 'no name'}), sha256 {config.sha256[:16]}...")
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
