"""What ``ballbot gen``'s options describe: the robot parameters (a description file, ``--set`` overrides on top)
and the bench rig (``--rig``/``--rig-*``, or ``--rig-from`` a recording's metadata).

Each is refused in one line (:class:`~model_gen.params.ModelGenError`) naming the option, before any model is built.
"""

from __future__ import annotations

import json
from collections.abc import Mapping, Sequence
from typing import TYPE_CHECKING, Any

from model_gen.params import ModelGenError, RobotParams, with_overrides

if TYPE_CHECKING:
    from model_gen.robot_config import RobotConfig
    from tribology.rig import BenchRig

# option (as the command line stores it) -> BenchRig field
RIG_OPTIONS = {
    "rig_mass": "mass",
    "rig_length": "length",
    "rig_arm_mass": "arm_mass",
    "rig_arm_inertia": "arm_inertia",
    "rig_added_inertia": "added_inertia",
}


def parse_overrides(items: Sequence[str]) -> dict[str, object]:
    """``--set GROUP.FIELD=VALUE`` items as {"group.field": value}, the value read as JSON where it is JSON."""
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


def bench_rig(o: Mapping[str, Any]) -> BenchRig | None:
    """The bench rig of the options ``o`` (``kind``, ``rig``, ``rig_from`` and :data:`RIG_OPTIONS`; SI units), or
    None when no rig option is given."""
    from tribology.rig import BenchRig

    given = {field: o[opt] for opt, field in RIG_OPTIONS.items() if o[opt] is not None}
    if o["rig"] is None and not given and not o["rig_from"]:
        return None
    if o["kind"] != "bench":
        raise ModelGenError("--rig options describe the bench rig; add --bench")
    if o["rig_from"]:
        if o["rig"] is not None or given:
            raise ModelGenError("--rig-from takes the whole rig from the recording; leave out --rig and --rig-*")
        from sysid.recording.load import load_recordings
        from sysid.recording.servo import rig_from_meta

        rec = load_recordings(o["rig_from"])[0]
        return rig_from_meta(rec.meta, rec.label)
    kind = o["rig"] or ("pendulum" if "mass" in given or "length" in given else "wheel")
    try:
        return BenchRig(kind, **given)
    except ValueError as exc:
        raise ModelGenError(f"--rig {kind}: {exc}") from None


def robot_params(robot_config: str | None, sets: Sequence[str]) -> tuple[RobotParams, RobotConfig | None]:
    """(RobotParams of the description file ``robot_config`` (default the asRoBallet robot) with the ``--set``
    items on top, the description read or None)."""
    config = None
    if robot_config:
        from model_gen.robot_config import read_robot_config

        config = read_robot_config(robot_config)
        if "]]>" in config.contents:  # the provenance is an XML CDATA section, which this would end
            raise ModelGenError(f"robot config {robot_config}: contains ']]>', which the model cannot store")
    base = config.params if config else RobotParams()
    if not sets:
        return base, config
    from model_gen.robot_config import check_physics

    try:
        params = with_overrides(base, parse_overrides(sets))
    except (TypeError, ValueError) as exc:
        raise ModelGenError(f"--set: {exc}") from None
    check_physics(params, "--set")  # the robot as a whole, as for a description file
    return params, config
