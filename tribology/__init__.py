"""Friction and actuator models, each defined once for CasADi, numpy and MJCF export."""

from ._backend import CASADI, MATH, NUMPY
from ._model import RotorModel
from ._parameter import Parameter
from ._stepping import decay_gain, friction_step, shrink
from .bench import BenchSimulator, BenchTrace, SensorSpec, ThermalSpec
from .coulomb_viscous import CoulombViscous
from .effects import (
    EFFECT_NAMES,
    Cogging,
    ComposedModel,
    CoulombAsymmetry,
    Deadzone,
    Effect,
    FrictionDrift,
    Latency,
    LuGre,
    PositionDependentFriction,
    Stribeck,
    effect_by_name,
)

__all__ = [
    "EFFECT_NAMES",
    "Cogging",
    "ComposedModel",
    "CoulombAsymmetry",
    "Deadzone",
    "Effect",
    "FrictionDrift",
    "Latency",
    "LuGre",
    "PositionDependentFriction",
    "Stribeck",
    "effect_by_name",
    "CASADI",
    "MATH",
    "NUMPY",
    "BenchSimulator",
    "BenchTrace",
    "CoulombViscous",
    "Parameter",
    "RotorModel",
    "SensorSpec",
    "ThermalSpec",
    "decay_gain",
    "friction_step",
    "shrink",
]
