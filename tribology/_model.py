"""Base class for rotor friction/actuator models.

Every model describes one motor + wheel rotor

    J*qdd = tau_drive(tau_applied, q) - Dv*qd - F_dry(qd, q, t, T)*Sign(qd)

with set-valued dry friction (the rotor stays stuck while the drive torque is
below breakaway). Subclasses override the hooks they change; the time stepping
in :func:`tribology._stepping.friction_step` is shared, and every hook is written
against a backend ``xp`` so one definition serves numpy, scalar math and CasADi.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

from ._backend import NUMPY
from ._parameter import Parameter
from ._stepping import friction_step


class RotorModel:
    """A rotor model: named parameters plus the physics hooks."""

    name: str = "rotor"
    parameters: tuple[Parameter, ...] = ()

    # -- parameters -----------------------------------------------------------------
    @classmethod
    def parameter(cls, name: str) -> Parameter:
        for p in cls.parameters:
            if p.name == name:
                return p
        raise KeyError(f"model {cls.name} has no parameter {name!r}")

    @classmethod
    def parameter_names(cls) -> tuple[str, ...]:
        return tuple(p.name for p in cls.parameters)

    @classmethod
    def nominal(cls, **overrides: float) -> dict[str, float]:
        """Nominal parameter dict, with ``overrides`` checked against the bounds."""
        values = {p.name: p.nominal for p in cls.parameters}
        for key, value in overrides.items():
            values[key] = cls.parameter(key).check(value)
        return values

    @classmethod
    def check(cls, values: Mapping[str, float]) -> dict[str, float]:
        """Validate a complete parameter dict (every name present and in range)."""
        missing = [n for n in cls.parameter_names() if n not in values]
        if missing:
            raise ValueError(f"model {cls.name} needs parameters {', '.join(missing)}")
        return {p.name: p.check(values[p.name]) for p in cls.parameters}

    # -- physics hooks (override as needed) --------------------------------------------
    def command_delay(self, p: Mapping[str, Any]) -> Any:
        """Transport delay between the torque command and the applied torque [s]."""
        return 0.0

    def applied_torque(self, p: Mapping[str, Any], tau_cmd: Any, xp=NUMPY) -> Any:
        """Torque the driver actually applies for a (delayed) command [N m]."""
        return tau_cmd

    def drive_torque(self, p: Mapping[str, Any], tau: Any, q: Any, xp=NUMPY) -> Any:
        """Applied torque plus position-dependent torques such as cogging [N m]."""
        return tau

    def dry_friction(self, p: Mapping[str, Any], v: Any, q: Any, t: Any, temp: Any, xp=NUMPY) -> tuple[Any, Any]:
        """Dry-friction magnitudes (F_pos, F_neg) [N m] opposing +/- motion."""
        raise NotImplementedError

    def inertia(self, p: Mapping[str, Any]) -> Any:
        return p["J"]

    def viscous(self, p: Mapping[str, Any]) -> Any:
        return p["Dv"]

    # -- derived ---------------------------------------------------------------------
    def step(self, p: Mapping[str, Any], v: Any, q: Any, tau: Any, h: float, t: Any = 0.0, temp: Any = 25.0, xp=NUMPY) -> Any:
        """Velocity [rad/s] after ``h`` seconds under the applied torque ``tau`` [N m]."""
        F_pos, F_neg = self.dry_friction(p, v, q, t, temp, xp)
        return friction_step(v, self.drive_torque(p, tau, q, xp), h, self.inertia(p), self.viscous(p), F_pos, F_neg, xp)

    def friction_torque(self, p: Mapping[str, Any], v: Any, q: Any = 0.0, t: Any = 0.0, temp: Any = 25.0, xp=NUMPY) -> Any:
        """Steady sliding friction torque at velocity ``v`` [N m] (the tau-vs-qd curve)."""
        F_pos, F_neg = self.dry_friction(p, v, q, t, temp, xp)
        return self.viscous(p) * v + xp.where(v > 0, F_pos, 0.0) - xp.where(v < 0, F_neg, 0.0)

    def breakaway(self, p: Mapping[str, Any]) -> tuple[float, float]:
        """Torques [N m] that start motion from rest in +/- direction at q = 0."""
        F_pos, F_neg = self.dry_friction(p, 0.0, 0.0, 0.0, 25.0, NUMPY)
        return float(F_pos), float(F_neg)
