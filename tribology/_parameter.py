"""The physical parameter descriptor shared by fitting, simulation and MJCF export, of motor and robot effects alike."""

from __future__ import annotations

import math
from dataclasses import dataclass, field


@dataclass(frozen=True)
class Parameter:
    """One named physical parameter.

    Attributes:
      name: symbol used everywhere (fit reports, MJCF provenance, CLI tables).
      units: SI units as text, e.g. ``"N m"``.
      nominal: default value, used as the initial guess and in simulations (a robot effect whose
        model carries the value reads it from the model; this is the generated model's).
      lower, upper: physical bounds; the fitter never leaves them.
      description: one line saying what the parameter is.
      mjcf: how the value lands in a MuJoCo model (element/attribute).
      scale: typical magnitude (of a robot parameter: of its deviation from nominal), used to scale the
        optimisation variables.
      probes: factors of the nominal value a screening also tries, for a parameter far from linear (a
        contact's time constant, a friction limit the model never reaches), where one Gauss-Newton step
        from nominal can miss.
    """

    name: str
    units: str
    nominal: float
    lower: float
    upper: float
    description: str = ""
    mjcf: str = ""
    scale: float = field(default=0.0)
    probes: tuple[float, ...] = ()

    def __post_init__(self) -> None:
        if not (self.lower <= self.nominal <= self.upper):
            raise ValueError(f"parameter {self.name}: nominal {self.nominal} outside [{self.lower}, {self.upper}]")
        if self.scale == 0.0:
            object.__setattr__(self, "scale", abs(self.nominal) or 1.0)

    def check(self, value: float) -> float:
        """Return ``value`` as float, or raise ValueError naming the parameter."""
        v = float(value)
        if not math.isfinite(v):
            raise ValueError(f"{self.name} must be finite, got {value!r}")
        if not (self.lower <= v <= self.upper):
            raise ValueError(
                f"{self.name}={v:g} {self.units} is outside its physical range "
                f"[{self.lower:g}, {self.upper:g}] {self.units}"
            )
        return v
