"""The twin written as an MJCF file (``ballbot gen --twin-effect``): ``twin_benchmark_spec`` with the concealed
physics and the robot description in its provenance, the model ``ballbot eval --model`` runs trials on."""

from __future__ import annotations

from collections.abc import Sequence

from model_gen.params import RobotParams
from model_gen.robot import read_provenance, set_provenance
from model_gen.robot_config import RobotConfig
from rl.twin.effects import parse_effects, twin_benchmark_spec
from sysid.output import write_atomic


def write_twin_mjcf(out: str, params: RobotParams, effects: Sequence[str], config: RobotConfig | None) -> str:
    """Write the twin of ``params`` with the concealed ``effects`` (NAME=VALUE) to ``out`` (parents made); the
    provenance holds the effects, their truth and the description ``config``. Returns the line saying so."""
    concealed = parse_effects(list(effects))
    spec = twin_benchmark_spec(params, concealed)
    m = spec.compile()
    info = {**read_provenance(m), "twin": {"effects": list(effects), "truth": concealed.truth(m)}}
    if config:
        info["robot_config"] = config.provenance()
    set_provenance(spec, info)
    write_atomic(out, spec.to_xml())
    return f"wrote {out} (robot twin, timestep {spec.option.timestep:g} s): concealed " + ", ".join(effects)
