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

from tribology._backend import NUMPY
from tribology._parameter import Parameter
from tribology._stepping import friction_step


class _either:
    """Method usable on the class (acting on a default instance) or on an instance.

    Composed models have per-instance parameter lists, while ``CoulombViscous.nominal()``
    should keep working on the class.
    """

    def __init__(self, fn):
        self.fn = fn
        self.__doc__ = fn.__doc__

    def __get__(self, obj, cls):
        target = obj if obj is not None else cls()
        return self.fn.__get__(target, cls)


class RotorModel:
    """A rotor model: named parameters plus the physics hooks."""

    name: str = "rotor"
    parameters: tuple[Parameter, ...] = ()
    n_extra_states: int = 0  # internal states besides velocity (e.g. LuGre bristle deflection)
    max_delay: float = 0.0  # largest command delay the model can express [s] (sizes the fit's lag stack)
    min_delay: float = 0.0  # smallest command delay [s] (lags below it are skipped)

    # -- parameters -----------------------------------------------------------------
    @_either
    def parameter(self, name: str) -> Parameter:
        for p in self.parameters:
            if p.name == name:
                return p
        raise KeyError(f"model {self.name} has no parameter {name!r}")

    @_either
    def parameter_names(self) -> tuple[str, ...]:
        return tuple(p.name for p in self.parameters)

    @_either
    def nominal(self, **overrides: float) -> dict[str, float]:
        """Nominal parameter dict, with ``overrides`` checked against the bounds."""
        values = {p.name: p.nominal for p in self.parameters}
        for key, value in overrides.items():
            values[key] = self.parameter(key).check(value)
        return values

    @_either
    def check(self, values: Mapping[str, float]) -> dict[str, float]:
        """Validate a complete parameter dict (every name present and in range)."""
        missing = [n for n in self.parameter_names() if n not in values]
        if missing:
            raise ValueError(f"model {self.name} needs parameters {', '.join(missing)}")
        return {p.name: p.check(values[p.name]) for p in self.parameters}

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

    def delayed_command(self, p: Mapping[str, Any], tau_lags: Any, h: Any, xp=NUMPY, first_lag: int = 0) -> Any:
        """Mean command acting over a step, from the lag stack tau_lags[j] = tau_cmd[k - j].

        With a zero-order-hold command delayed by d = (m + f)*h, the step sees
        tau[k-m] for (1-f)*h and tau[k-m-1] for f*h, i.e. weights
        w_j = max(0, 1 - |d/h - j|). Used by the fit; the bench simulator applies
        the delay exactly from its command history instead. Lags below ``first_lag``
        are known to carry zero weight (delay >= min_delay) and are skipped.
        """
        d = self.command_delay(p)
        if isinstance(d, (int, float)) and d == 0.0:
            return tau_lags[0]
        x = d / h
        return sum(xp.fmax(0.0, 1.0 - xp.fabs(x - j)) * tau_lags[j] for j in range(first_lag, len(tau_lags)))

    def inertia(self, p: Mapping[str, Any]) -> Any:
        return p["J"]

    def viscous(self, p: Mapping[str, Any]) -> Any:
        return p["Dv"]

    # -- derived ---------------------------------------------------------------------
    def step(
        self, p: Mapping[str, Any], v: Any, q: Any, tau: Any, h: float, t: Any = 0.0, temp: Any = 25.0, xp=NUMPY
    ) -> Any:
        """Velocity [rad/s] after ``h`` seconds under the applied torque ``tau`` [N m]."""
        F_pos, F_neg = self.dry_friction(p, v, q, t, temp, xp)
        return friction_step(v, self.drive_torque(p, tau, q, xp), h, self.inertia(p), self.viscous(p), F_pos, F_neg, xp)

    def step_state(
        self,
        p: Mapping[str, Any],
        v: Any,
        extra: tuple,
        q: Any,
        tau: Any,
        h: float,
        t: Any = 0.0,
        temp: Any = 25.0,
        xp=NUMPY,
    ) -> tuple[Any, tuple]:
        """(velocity, extra states) after one step; models with internal states override this."""
        return self.step(p, v, q, tau, h, t, temp, xp), extra

    def initial_extra(self) -> tuple:
        return (0.0,) * self.n_extra_states

    def friction_torque(
        self, p: Mapping[str, Any], v: Any, q: Any = 0.0, t: Any = 0.0, temp: Any = 25.0, xp=NUMPY
    ) -> Any:
        """Steady sliding friction torque at velocity ``v`` [N m] (the tau-vs-qd curve)."""
        F_pos, F_neg = self.dry_friction(p, v, q, t, temp, xp)
        return self.viscous(p) * v + xp.where(v > 0, F_pos, 0.0) - xp.where(v < 0, F_neg, 0.0)

    def breakaway(self, p: Mapping[str, Any]) -> tuple[float, float]:
        """Torques [N m] that start motion from rest in +/- direction at q = 0."""
        F_pos, F_neg = self.dry_friction(p, 0.0, 0.0, 0.0, 25.0, NUMPY)
        return float(F_pos), float(F_neg)
