"""Coulomb + viscous + inertia: the paper's motor model I*qdd = tau - Dv*qd - Dc*sign(qd)."""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

from tribology._backend import NUMPY
from tribology._model import RotorModel
from tribology._parameter import Parameter

J = Parameter(
    "J",
    "kg m^2",
    6e-4,
    1e-6,
    1.0,
    description="rotor + wheel inertia about the motor axis",
    mjcf="joint/@armature (plus the wheel body's own inertia)",
    scale=1e-3,
)
DC = Parameter(
    "Dc",
    "N m",
    0.10,
    0.0,
    5.5,
    description="Coulomb (dry) friction torque; also the breakaway torque",
    mjcf="joint/@frictionloss",
    scale=0.1,
)
DV = Parameter(
    "Dv",
    "N m s/rad",
    0.005,
    1e-7,
    1.0,
    description="viscous friction coefficient",
    mjcf="joint/@damping",
    scale=0.01,
)


class CoulombViscous(RotorModel):
    """J*qdd = tau - Dv*qd - Dc*Sign(qd); stuck while |tau| <= Dc."""

    name = "coulomb_viscous"
    parameters = (J, DC, DV)

    def dry_friction(
        self, p: Mapping[str, Any], v: Any, q: Any, t: Any, temp: Any, xp=NUMPY, tau: Any = 0.0
    ) -> tuple[Any, Any]:
        return p["Dc"], p["Dc"]
