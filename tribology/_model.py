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
    min_delay: float = 0.0  # smallest command delay [s]; negative for states that lead their commands (a logger offset)
    load_dependent: bool = False  # dry friction depends on the transmitted torque (dry_friction takes tau=)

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

    def dry_friction(
        self, p: Mapping[str, Any], v: Any, q: Any, t: Any, temp: Any, xp=NUMPY, tau: Any = 0.0
    ) -> tuple[Any, Any]:
        """Dry-friction magnitudes (F_pos, F_neg) [N m] opposing +/- motion.

        ``tau`` is the torque the drive transmits over the step (after the command
        path and :meth:`drive_torque`); it is passed only when ``load_dependent`` is
        set, so overrides that ignore it may leave the keyword out.
        """
        raise NotImplementedError

    def _dry(self, p: Mapping[str, Any], v: Any, q: Any, t: Any, temp: Any, xp, tau: Any) -> tuple[Any, Any]:
        if self.load_dependent:
            return self.dry_friction(p, v, q, t, temp, xp, tau=tau)
        return self.dry_friction(p, v, q, t, temp, xp)

    def _load_slopes(self, p: Mapping[str, Any], v: Any, q: Any, t: Any, temp: Any, xp) -> tuple[Any, Any, Any, Any]:
        """(F_pos, F_neg) at zero transmitted torque and their slopes dF/d|tau| along the torque driving each way.

        Dry friction is affine in |tau| on each side of zero; +/- motion is driven by a positive/negative
        torque, so F_pos's slope is taken at tau = +1 N m and F_neg's at tau = -1 N m.
        """
        F0p, F0n = self._dry(p, v, q, t, temp, xp, 0.0)
        if not self.load_dependent:
            return F0p, F0n, 0.0, 0.0
        F1p, _ = self._dry(p, v, q, t, temp, xp, 1.0)
        _, F1n = self._dry(p, v, q, t, temp, xp, -1.0)
        return F0p, F0n, F1p - F0p, F1n - F0n

    def delayed_command(self, p: Mapping[str, Any], lags: Any, h: Any, xp=NUMPY) -> Any:
        """Mean command acting over a step [0, h] when the command is delayed by d = command_delay(p) [N m].

        ``lags`` lists (tau_j, start_j, end_j): command tau_j was held over [start_j, end_j],
        times relative to the step's start [s] (earlier samples have negative times, later
        ones (leads, for a negative delay) positive). The delayed command over the step is
        the zero-order hold seen through the window [-d, h - d]:

            tau_eff = sum_j tau_j * max(0, min(end_j, h - d) - max(start_j, -d)) / h

        which is exact for any delay and for jittered sample times (for a uniform step it
        is the linear interpolation w_j = max(0, 1 - |d/h - j|)). Used by the fit; the bench
        simulator applies the delay from its command history instead.
        """
        d = self.command_delay(p)
        total = 0.0
        for tau_j, start_j, end_j in lags:
            total = total + tau_j * xp.fmax(0.0, xp.fmin(end_j, h - d) - xp.fmax(start_j, -d))
        return total / h

    def inertia(self, p: Mapping[str, Any]) -> Any:
        return p["J"]

    def viscous(self, p: Mapping[str, Any]) -> Any:
        return p["Dv"]

    # -- derived ---------------------------------------------------------------------
    def step(
        self,
        p: Mapping[str, Any],
        v: Any,
        q: Any,
        tau: Any,
        h: float,
        t: Any = 0.0,
        temp: Any = 25.0,
        xp=NUMPY,
        external: Any = None,
    ) -> Any:
        """Velocity [rad/s] after ``h`` seconds under the applied torque ``tau`` [N m].

        The drive torque is constant over the step, so a load-dependent dry friction
        is a constant per step too and the set-valued step stays exact. ``external`` [N m]
        is a torque the load puts on the axis (a pendulum's gravity): it moves the rotor
        but is not transmitted by the drive, so a load-dependent friction does not see it.
        """
        drive = self.drive_torque(p, tau, q, xp)
        F_pos, F_neg = self._dry(p, v, q, t, temp, xp, drive)
        push = drive if external is None else drive + external
        return friction_step(v, push, h, self.inertia(p), self.viscous(p), F_pos, F_neg, xp)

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
        external: Any = None,
    ) -> tuple[Any, tuple]:
        """(velocity, extra states) after one step; models with internal states override this.

        ``external`` [N m]: a load torque on the axis, not transmitted by the drive (see :meth:`step`)."""
        if external is None:  # models that override step() without the keyword keep working
            return self.step(p, v, q, tau, h, t, temp, xp), extra
        return self.step(p, v, q, tau, h, t, temp, xp, external=external), extra

    def reset_extra(self, p: Mapping[str, Any], v: Any, tau: Any, xp=NUMPY) -> tuple:
        """Internal states consistent with a measured velocity ``v`` and drive ``tau`` (a fit's restart point)."""
        return self.initial_extra()

    def initial_extra(self) -> tuple:
        return (0.0,) * self.n_extra_states

    def friction_torque(
        self, p: Mapping[str, Any], v: Any, q: Any = 0.0, t: Any = 0.0, temp: Any = 25.0, xp=NUMPY
    ) -> Any:
        """Steady sliding friction torque at velocity ``v`` [N m] (the tau-vs-qd curve).

        At steady sliding the transmitted torque equals this torque. With dry friction
        F = F0 + k*|tau| (load-dependent), tau = Dv*v + F0 + k*tau for v > 0 gives
        tau = (Dv*v + F0)/(1 - k), and tau = (Dv*v - F0)/(1 - k) for v < 0; k = 0 is
        the plain curve.
        """
        F_pos, F_neg, k_pos, k_neg = self._load_slopes(p, v, q, t, temp, xp)
        Dv = self.viscous(p)
        if not self.load_dependent:
            return Dv * v + xp.where(v > 0, F_pos, 0.0) - xp.where(v < 0, F_neg, 0.0)
        return xp.where(v > 0, (Dv * v + F_pos) / (1.0 - k_pos), xp.where(v < 0, (Dv * v - F_neg) / (1.0 - k_neg), 0.0))

    def breakaway(self, p: Mapping[str, Any]) -> tuple[float, float]:
        """Torques [N m] that start motion from rest in +/- direction at q = 0.

        Stuck while |tau| <= F0 + k*|tau|, so motion starts at F0/(1 - k).
        """
        F_pos, F_neg, k_pos, k_neg = self._load_slopes(p, 0.0, 0.0, 0.0, 25.0, NUMPY)
        return float(F_pos / (1.0 - k_pos)), float(F_neg / (1.0 - k_neg))
