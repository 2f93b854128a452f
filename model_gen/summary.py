"""What ``ballbot gen`` adds to and says about a model ``generate`` wrote: the robot description in its provenance
and header comment, and the summary lines (size, bench rig, description, physics speed, identified wheels)."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import mujoco

from model_gen.params import DutyDrive
from model_gen.robot import PROVENANCE_TEXT, set_provenance
from model_gen.robot_config import RobotConfig
from sysid.output import write_atomic
from sysid.provenance import sha256_file
from tribology.rig import BenchRig


def add_robot_config(path: Path, info: dict[str, Any], entry: dict[str, Any]) -> dict[str, Any]:
    """Put the description file (path, sha256, contents) into the written model's provenance and header comment,
    as generate() does for fit reports; returns ``info`` with the new file's sha256 and the entry."""
    spec = mujoco.MjSpec.from_file(str(path))
    prov = json.loads(spec.text(PROVENANCE_TEXT).data)
    prov["robot_config"] = entry
    set_provenance(spec, prov)
    spec.comment = f"{spec.comment}\nrobot config {entry['path']} sha256 {entry['sha256']}"
    spec.compile()
    write_atomic(path, spec.to_xml())
    return {**info, "sha256": sha256_file(path), "robot_config": {k: v for k, v in entry.items() if k != "contents"}}


def summary_lines(path: Path, info: dict[str, Any], rig: BenchRig | None, config: RobotConfig | None) -> list[str]:
    """The model's size and mass [kg], the bench rig's inertia [kg m^2] and gravity torque [N m], the description
    file, the physics speed, each identified wheel (with its frictionloss softness), and how to view it."""
    lines = [
        f"wrote {path} ({info['kind']}): nq {info['nq']}, nv {info['nv']}, nu {info['nu']}, "
        f"{info['n_bodies']} bodies, {info['n_hinges']} hinge joints, mass {info['mass']:.3f} kg"
    ]
    if rig is not None:
        line = f"  rig {rig.kind}: adds {rig.inertia:.4g} kg m^2 about the axis"
        if rig.kind == "pendulum":
            line += f", gravity torque up to {rig.gravity_moment:.4g} N m (mass {rig.mass:g} kg at {rig.length:g} m)"
        lines.append(line)
    if config:
        lines.append(f"  robot config {config.path} ({config.name or 'no name'}), sha256 {config.sha256[:16]}...")
        if config.params.wheel_drive is not None:
            lines.append(_duty_line(config.params.wheel_drive))
    if "steps_per_s" in info:
        lines.append(
            f"  speed: {info['steps_per_s']:.0f} physics steps/s on one core "
            f"({info['realtime_factor']:.1f}x real time, {info['mean_contacts']:.1f} contacts on average)"
        )
    for joint, e in info.get("identified", {}).get("wheels", {}).items():
        lines.append(_wheel_line(joint, e))
    lines.append(f"  view: python -m mujoco.viewer --mjcf {path}")
    return lines


def _duty_line(dd: DutyDrive) -> str:
    """The duty-driven wheels: motor constants, and at the wheel the stall torque, free speed and back-EMF damping."""
    return (
        f"  wheels: duty-driven dcmotors (ctrl = duty in [-1, 1]): kt {dd.kt:.4g} N m/A, R {dd.R:.4g} ohm, supply "
        f"{dd.supply:.4g} V, gear {dd.gear:g}; at the wheel stall {dd.stall_torque:.4g} N m, free-running "
        f"{dd.free_speed:.4g} rad/s, back-EMF damping {dd.back_emf_damping:.4g} N m s/rad"
    )


def _wheel_line(joint: str, e: dict[str, Any]) -> str:
    """One identified wheel: J [kg m^2], Dc [N m], Dv [N m s/rad], motor, and the tuned frictionloss softness."""
    v, t = e["values"], e.get("friction_softness")
    line = f"  {joint}: J {v['J']:.4g} kg m^2, Dc {v['Dc']:.4g} N m, Dv {v['Dv']:.4g} N m s/rad (motor {e['motor']})"
    if t:
        line += (
            f"; frictionloss softness solref {t['solreffriction']} solimp {t['solimpfriction'][:2]}: "
            f"creep {t['creep']:.2g} rad/s (limit {t['creep_limit']:.2g}), breakaway "
            f"{t['breakaway_pos'] if t['breakaway_pos'] is None else round(t['breakaway_pos'], 4)} N m "
            f"(fit {t['breakaway_target']:.4f})" + ("" if t["ok"] else "  WARNING: targets not met")
        )
    return line
