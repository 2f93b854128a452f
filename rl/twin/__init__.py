"""An emulated robot twin with concealed physics: the generated robot with hidden changes, balanced by the
project's LQR (designed on the nominal model) through a command script, its sensors sampled like a real robot's.

For tests and the demo of a robot-level sim-vs-real diagnosis: ``meta["truth"]`` of the recording states
the concealed physics, which a diagnosis never reads. ``ballbot log --experiment balance`` runs it.
"""

from rl.twin.effects import (
    EFFECT_OPTIONS,
    TWIN_TIMESTEP,
    ConcealedEffects,
    TwinEffectError,
    parse_effects,
    twin_benchmark_spec,
    twin_model,
    twin_spec,
    wheel_ball_pairs,
)
from rl.twin.run import (
    Quantiser,
    SensorNoise,
    TwinError,
    TwinFallError,
    TwinRunOptions,
    TwinSetup,
    check_run_args,
    nominal_setup,
    run_twin,
)
from rl.twin.script import SCRIPTS, BalanceScript, ScriptError, Segment

__all__ = [
    "EFFECT_OPTIONS",
    "TWIN_TIMESTEP",
    "BalanceScript",
    "SCRIPTS",
    "ConcealedEffects",
    "Quantiser",
    "ScriptError",
    "Segment",
    "SensorNoise",
    "TwinEffectError",
    "TwinError",
    "TwinFallError",
    "TwinRunOptions",
    "TwinSetup",
    "check_run_args",
    "nominal_setup",
    "parse_effects",
    "run_twin",
    "twin_benchmark_spec",
    "twin_model",
    "twin_spec",
    "wheel_ball_pairs",
]
