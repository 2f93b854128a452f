"""Torque-command profiles for motor experiments (used by the logger and the synthetic data).

All profiles are sampled at ``rate_hz`` and return torque [N m] per sample.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass, field

import numpy as np


@dataclass(frozen=True)
class RampExperiment:
    """The paper's experiment: torque rising until breakaway and beyond, then back to zero.

    Each phase ramps 0 -> +-peak at ``rate`` [N m/s], holds ``hold`` s, ramps back
    to 0 at the same rate and rests ``rest`` s (the wheel coasts to a stop).
    ``directions`` is "pos", "neg" or "both"; the pattern repeats ``cycles`` times.
    """

    rate: float = 0.1
    peak: float = 0.2
    hold: float = 0.0
    rest: float = 1.0
    directions: str = "both"
    cycles: int = 1
    lead: float = 0.5
    kind: str = field(default="ramp", init=False)

    def __post_init__(self) -> None:
        if self.rate <= 0 or self.peak <= 0:
            raise ValueError("ramp rate and peak must be positive")
        if self.directions not in ("pos", "neg", "both"):
            raise ValueError("directions must be pos, neg or both")
        if self.cycles < 1 or self.hold < 0 or self.rest < 0 or self.lead < 0:
            raise ValueError("cycles >= 1 and hold, rest, lead >= 0 are required")

    def profile(self, rate_hz: float = 500.0) -> np.ndarray:
        dt = 1.0 / rate_hz
        t_ramp = self.peak / self.rate
        up = np.arange(0.0, t_ramp, dt) * self.rate
        phase = np.concatenate(
            [
                up,
                np.full(int(round(self.hold * rate_hz)), self.peak),
                self.peak - up,
                np.zeros(int(round(self.rest * rate_hz))),
            ]
        )
        signs = {"pos": [1.0], "neg": [-1.0], "both": [1.0, -1.0]}[self.directions]
        parts = [np.zeros(int(round(self.lead * rate_hz)))]
        for _ in range(self.cycles):
            parts += [s * phase for s in signs]
        return np.concatenate(parts)

    def describe(self) -> dict:
        return asdict(self)


@dataclass(frozen=True)
class HoldExperiment:
    """Steps of constant torque ``levels`` [N m], each held ``hold`` s, separated by ``rest`` s at zero."""

    levels: tuple[float, ...] = (0.05, 0.15, -0.05, -0.15)
    hold: float = 2.0
    rest: float = 1.0
    lead: float = 0.5
    kind: str = field(default="hold", init=False)

    def profile(self, rate_hz: float = 500.0) -> np.ndarray:
        parts = [np.zeros(int(round(self.lead * rate_hz)))]
        for level in self.levels:
            parts += [np.full(int(round(self.hold * rate_hz)), float(level)), np.zeros(int(round(self.rest * rate_hz)))]
        return np.concatenate(parts)

    def describe(self) -> dict:
        return {**asdict(self), "levels": list(self.levels)}


@dataclass(frozen=True)
class ChirpExperiment:
    """Sine sweep ``offset + amplitude*sin(phi(t))`` from ``f0`` to ``f1`` Hz over ``duration`` s (log sweep)."""

    amplitude: float = 0.2
    offset: float = 0.0
    f0: float = 0.2
    f1: float = 10.0
    duration: float = 20.0
    lead: float = 0.5
    kind: str = field(default="chirp", init=False)

    def __post_init__(self) -> None:
        if not (0 < self.f0 < self.f1) or self.duration <= 0:
            raise ValueError("chirp needs 0 < f0 < f1 and a positive duration")

    def profile(self, rate_hz: float = 500.0) -> np.ndarray:
        t = np.arange(0.0, self.duration, 1.0 / rate_hz)
        k = math.log(self.f1 / self.f0) / self.duration
        phase = 2 * math.pi * self.f0 * (np.exp(k * t) - 1.0) / k
        sweep = self.offset + self.amplitude * np.sin(phase)
        return np.concatenate(
            [np.zeros(int(round(self.lead * rate_hz))), sweep, np.zeros(int(round(self.lead * rate_hz)))]
        )

    def describe(self) -> dict:
        return asdict(self)


EXPERIMENTS = {"ramp": RampExperiment, "hold": HoldExperiment, "chirp": ChirpExperiment}


def make_experiment(kind: str, **options) -> RampExperiment | HoldExperiment | ChirpExperiment:
    """Build an experiment by name, ignoring options that do not apply to it (None = default)."""
    try:
        cls = EXPERIMENTS[kind]
    except KeyError:
        raise ValueError(f"unknown experiment {kind!r}; choose from {', '.join(EXPERIMENTS)}") from None
    names = set(cls.__dataclass_fields__) - {"kind"}
    return cls(**{k: v for k, v in options.items() if k in names and v is not None})
