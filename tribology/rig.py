"""What the motor drives on the bench: a free wheel or a pendulum arm, plus optional known inertia.

The rig's inertia and torques are known from its geometry, so the identification keeps them
out of the motor's parameters: the motor model's ``J`` is then the motor-side inertia (rotor
reflected through the gear, the wheel for the free-wheel rig) and the rig adds

    J_rig   = m*l^2 + m_arm*l^2/3 + arm_inertia + added_inertia          [kg m^2]
    tau_rig = -(m + m_arm/2)*g*l*sin(q)                                   [N m]

for a point mass ``m`` at ``length`` l on a uniform rod of mass ``m_arm`` (BAM's pendulum:
``mass``, ``length``, ``arm_mass``), ``q = 0`` with the arm hanging straight down (the stable
equilibrium), positive ``q`` the motor's positive direction. ``arm_inertia`` is a bracket or
hub whose centre of mass is on the motor axis (inertia, no gravity torque); ``added_inertia``
is a known flywheel or disk on the axis, on either rig.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass
from typing import Any

from tribology.errors import ParameterError

GRAVITY = 9.80665  # m/s^2, standard gravity (BAM's value)
RIG_KINDS = ("wheel", "pendulum")


@dataclass(frozen=True)
class BenchRig:
    """The load on the motor axis: ``kind`` ``wheel`` (free wheel) or ``pendulum``; SI units (kg, m, kg m^2)."""

    kind: str = "wheel"
    mass: float = 0.0  # kg, point mass at ``length`` (pendulum)
    length: float = 0.0  # m, axis to the point mass (pendulum)
    arm_mass: float = 0.0  # kg, uniform rod from the axis to the mass (pendulum)
    arm_inertia: float = 0.0  # kg m^2, bracket/hub about the axis, centre of mass on the axis
    added_inertia: float = 0.0  # kg m^2, known extra inertia on the axis (either rig)
    gravity: float = GRAVITY  # m/s^2

    def __post_init__(self) -> None:
        if self.kind not in RIG_KINDS:
            raise ParameterError(f"rig kind {self.kind!r}; expected one of {', '.join(RIG_KINDS)}")
        limits = {
            "mass": (0.0, 50.0, "kg"),
            "length": (0.0, 5.0, "m"),
            "arm_mass": (0.0, 50.0, "kg"),
            "arm_inertia": (0.0, 10.0, "kg m^2"),
            "added_inertia": (0.0, 10.0, "kg m^2"),
            "gravity": (0.0, 30.0, "m/s^2"),
        }
        for name, (lo, hi, units) in limits.items():
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
                raise ParameterError(f"rig {name} is {v!r}; expected a number in {units}")
            if not lo <= v <= hi:
                hint = " (in g or mm?)" if v > hi and name in ("mass", "length", "arm_mass") else ""
                raise ParameterError(f"rig {name} is {v:g} {units}, outside [{lo:g}, {hi:g}] {units}{hint}")
        if self.kind == "pendulum":
            if self.length <= 0.0 or self.mass + self.arm_mass <= 0.0:
                raise ParameterError("a pendulum rig needs a positive length [m] and mass [kg] (or arm_mass)")
        elif self.mass or self.length or self.arm_mass:
            raise ParameterError("a wheel rig has no mass, length or arm_mass (use kind 'pendulum')")

    @property
    def inertia(self) -> float:
        """Inertia the rig adds about the motor axis [kg m^2]."""
        arm = self.mass * self.length**2 + self.arm_mass * self.length**2 / 3.0
        return arm + self.arm_inertia + self.added_inertia

    @property
    def gravity_moment(self) -> float:
        """Peak gravity torque (m + m_arm/2)*g*l [N m], reached with the arm horizontal."""
        return (self.mass + 0.5 * self.arm_mass) * self.gravity * self.length

    def torque(self, q: Any, xp=math) -> Any:
        """Gravity torque on the axis at angle ``q`` [rad] (0 hanging down) [N m]; 0 for the wheel."""
        if self.kind != "pendulum":
            return 0.0
        return -self.gravity_moment * xp.sin(q)

    def small_angle_period(self, motor_inertia: float = 0.0) -> float:
        """Period [s] of small free swings, 2*pi*sqrt(I/(m_eff*g*l)), with ``motor_inertia`` [kg m^2] added to I."""
        if self.kind != "pendulum":
            raise ValueError("only a pendulum rig swings")
        return 2.0 * math.pi * math.sqrt((self.inertia + motor_inertia) / self.gravity_moment)

    def to_json(self) -> dict[str, Any]:
        """The fields as a JSON-safe dict (the ``rig`` metadata of a recording)."""
        return {k: float(v) if k != "kind" else v for k, v in asdict(self).items()}

    @classmethod
    def from_json(cls, data: Any) -> BenchRig:
        """A rig from :meth:`to_json` output; ParameterError (a ValueError) naming an unknown or bad key."""
        if not isinstance(data, dict):
            raise ParameterError(f"rig is {data!r}; expected an object with kind, mass [kg], length [m], ...")
        known = set(cls.__dataclass_fields__)
        extra = sorted(set(data) - known)
        if extra:
            raise ParameterError(f"rig has unknown key(s) {', '.join(extra)}; known: {', '.join(sorted(known))}")
        return cls(**data)
