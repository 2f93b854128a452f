"""Friction and actuator models, each defined once for CasADi, numpy and MJCF export."""

from tribology._backend import CASADI, MATH, NUMPY
from tribology._model import RotorModel
from tribology._parameter import Parameter
from tribology._stepping import decay_gain, friction_step, shrink
from tribology.coulomb_viscous import CoulombViscous
from tribology.dc_motor import DCMotor
from tribology.effects import (
    EFFECT_NAMES,
    Cogging,
    ComposedModel,
    CoulombAsymmetry,
    Deadzone,
    Effect,
    FrictionDrift,
    Latency,
    LoadFriction,
    LuGre,
    PositionDependentFriction,
    Stribeck,
    effect_by_name,
)
from tribology.simulator import BenchSimulator, BenchTrace, SensorSpec, ThermalSpec

__all__ = [
    "EFFECT_NAMES",
    "Cogging",
    "ComposedModel",
    "CoulombAsymmetry",
    "Deadzone",
    "Effect",
    "FrictionDrift",
    "Latency",
    "LoadFriction",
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
    "DCMotor",
    "Parameter",
    "RotorModel",
    "SensorSpec",
    "ThermalSpec",
    "decay_gain",
    "friction_step",
    "shrink",
]
