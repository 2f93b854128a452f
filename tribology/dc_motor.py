"""Voltage-driven (brushed or PWM-driven) DC motor as an :class:`~tribology.effects.Effect`.

The command is the terminal voltage V [V] (PWM duty times the supply voltage). With the
quasi-static electrical model (inductance neglected: the electrical time constant L/R of
small motors is well below a millisecond) the current is i = (V - ke*qd)/R and the torque

    tau = kt*i = kt/R*V - kt^2/R*qd,        ke = kt in SI units (N m/A = V s/rad),

so the motor is a torque source kt/R*V plus a velocity-proportional damping kt^2/R (the
back-EMF). ``to_torque`` gives the first part, ``damping`` the second, which
:class:`~tribology.ComposedModel` adds to ``Dv`` in ``viscous(p)``: the set-valued step
integrates it exactly, like the mechanical damping. The conversion runs after every other
effect's command hooks, whatever the list order, so a latency delays the voltage and a dead
band acts on the voltage (its width is then in volts).

All values are at the output shaft (the gear ratio N included: kt = N*kt_motor, and the
reflected rotor inertia N^2*J_rotor is part of J). Bounds cover small gear motors (N20:
kt about 0.1-0.5 N m/A after the gear, R up to tens of ohm) to quasi-direct-drive motors
(kt 0.5-2 N m/A, R 0.05-1 ohm).

Identifiability from velocity alone: with the steady speed and the transients of

    J*qdd = kt/R*V - (kt^2/R + Dv)*qd - Dc*sign(qd)

only the three ratios kt/(R*J), (kt^2/R + Dv)/J and Dc/J can be told from qd(t) under a
known V(t): scaling J, kt/R, kt^2/R + Dv and Dc by the same factor leaves the motion
unchanged, and kt^2/R trades against Dv. Five parameters, three combinations: two of
{kt, R, J} must be known (datasheet, a stall-current or resistance measurement, the rig's
inertia) for the rest to be fitted.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

from tribology._parameter import Parameter
from tribology.effects import Effect

KT = Parameter(
    "kt",
    "N m/A",
    0.3,
    1e-3,
    20.0,
    "torque constant at the output shaft (= back-EMF constant ke in V s/rad)",
    "dcmotor/@motorconst 'kt kt'",
    0.3,
)
R = Parameter("R", "ohm", 3.0, 0.01, 200.0, "terminal (winding + driver) resistance", "dcmotor/@resistance", 3.0)


class DCMotor(Effect):
    """Terminal voltage V [V] -> torque kt/R*(V - kt*qd): a torque source kt/R*V and back-EMF damping kt^2/R."""

    name = "dc_motor"
    parameters = (KT, R)
    mjcf = "actuator -> dcmotor input=voltage motorconst='kt kt' resistance=R (ctrl is volts)"
    description = "voltage-driven DC motor, quasi-static electrical model (inductance neglected)"

    def to_torque(self, p: Mapping[str, Any], u: Any, xp) -> Any:
        return p["kt"] / p["R"] * u

    def damping(self, p: Mapping[str, Any]) -> Any:
        return p["kt"] * p["kt"] / p["R"]

    def magnitude(self, p: Mapping[str, float]) -> str:
        kt, r = p["kt"], p["R"]
        return f"kt={kt:.4g} N m/A, R={r:.4g} ohm, back-EMF damping kt^2/R={kt * kt / r:.4g} N m s/rad"


def steady_speed(p: Mapping[str, float], voltage: float) -> float:
    """Steady speed [rad/s] under a constant voltage: (V*kt/R - Dc)/(Dv + kt^2/R), 0 below breakaway."""
    drive = abs(voltage) * p["kt"] / p["R"]
    if drive <= p["Dc"]:
        return 0.0
    speed = (drive - p["Dc"]) / (p["Dv"] + p["kt"] ** 2 / p["R"])
    return speed if voltage > 0 else -speed
