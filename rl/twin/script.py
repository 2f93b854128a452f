"""The twin's command script: station keeping, velocity steps, turns, a push and rest, in an order drawn from a seed.

Commands are (vx [m/s], vy [m/s], wz [rad/s]) in the heading frame, as the LQR's velocity task takes
them (``rl.control.lqr.LQRController`` ramps its reference to a commanded step at 0.5 m/s^2 and
1 rad/s^2, or the script's ``yaw_accel``, so the script commands steps). A push is a horizontal force
[N] on the torso's centre of mass (``xfrc_applied``), world frame.

Named scripts (``SCRIPTS``, ``BalanceScript.named``): ``mixed`` (every block, the default) and ``spin``
(short turns that start and stop at 20 rad/s^2: the floor's spin torque passes the nominal model's
torsional friction limit, which a higher torsional friction needs to show).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from tribology.errors import BallbotError


class ScriptError(BallbotError):
    """A bad command script."""


@dataclass(frozen=True)
class Segment:
    """One piece of the script: from ``t0`` to ``t1`` [s] the command ``cmd`` (vx, vy, wz), the push ``force`` [N]."""

    kind: str  # "station", "vx", "vy", "turn", "push", "rest"
    t0: float
    t1: float
    cmd: tuple[float, float, float] = (0.0, 0.0, 0.0)
    force: tuple[float, float, float] = (0.0, 0.0, 0.0)

    def to_json(self) -> dict:
        return {"kind": self.kind, "t0": self.t0, "t1": self.t1, "cmd": list(self.cmd), "force": list(self.force)}


KINDS = ("vx", "vy", "turn", "push", "rest")


@dataclass
class BalanceScript:
    """A randomised balance script of ``duration`` [s] drawn from ``seed``.

    It starts with ``lead`` s of station keeping, then draws blocks from a shuffled deck (velocity
    steps in x and in y of ``speed`` m/s with a random sign, turns at ``yaw_rate`` rad/s for
    ``turn_time`` s, a push of ``push_force`` N for ``push_time`` s in a random horizontal
    direction, rest), each followed by ``settle`` s at zero command; the deck is reshuffled when it
    runs out, and the last ``tail`` s are rest. Every magnitude is drawn uniformly from its range.
    """

    seed: int = 0
    duration: float = 60.0
    lead: float = 2.0
    speed: tuple[float, float] = (0.2, 0.4)  # m/s
    move_time: tuple[float, float] = (2.0, 3.5)  # s
    yaw_rate: tuple[float, float] = (0.5, 1.0)  # rad/s
    turn_time: tuple[float, float] = (3.0, 5.0)  # s
    push_force: tuple[float, float] = (20.0, 40.0)  # N
    push_time: tuple[float, float] = (0.1, 0.2)  # s
    rest_time: tuple[float, float] = (1.5, 3.0)  # s
    settle: tuple[float, float] = (1.5, 2.5)  # s at zero command after a block
    tail: float = 1.0  # s
    kinds: tuple[str, ...] = KINDS
    yaw_accel: float | None = None  # rad/s^2, the controller's yaw-rate ramp (None: the controller's own)
    _segments: list[Segment] | None = field(default=None, repr=False, compare=False)

    def __post_init__(self) -> None:
        if not (math.isfinite(self.duration) and self.duration > 0):
            raise ScriptError(f"duration must be positive (got {self.duration:g} s)")
        if self.duration > 3600:
            raise ScriptError(f"duration {self.duration:g} s is more than an hour")
        bad = [k for k in self.kinds if k not in KINDS]
        if bad or not self.kinds:
            raise ScriptError(f"unknown script block(s) {bad or '(none)'}; choose from {', '.join(KINDS)}")
        if self.yaw_accel is not None and not (math.isfinite(self.yaw_accel) and self.yaw_accel > 0):
            raise ScriptError(f"yaw_accel must be positive (got {self.yaw_accel:g} rad/s^2)")
        for name in ("speed", "move_time", "yaw_rate", "turn_time", "push_force", "push_time", "rest_time", "settle"):
            lo, hi = getattr(self, name)
            if not 0 <= lo <= hi:
                raise ScriptError(f"{name} range ({lo:g}, {hi:g}) must be 0 <= lo <= hi")

    @classmethod
    def named(cls, name: str, seed: int = 0, duration: float = 60.0) -> BalanceScript:
        """The script ``name`` of ``SCRIPTS`` drawn from ``seed``, ``duration`` [s] long."""
        if name not in SCRIPTS:
            raise ScriptError(f"unknown script {name!r}; choose from {', '.join(SCRIPTS)}")
        return cls(seed=seed, duration=duration, **SCRIPTS[name])

    def segments(self) -> list[Segment]:
        """The script as consecutive segments covering [0, duration]."""
        if self._segments is None:
            self._segments = self._draw()
        return self._segments

    def _draw(self) -> list[Segment]:
        rng = np.random.default_rng(np.random.SeedSequence([int(self.seed), 0x7717]))
        out: list[Segment] = []
        end = self.duration - self.tail
        t = min(self.lead, self.duration)
        out.append(Segment("station", 0.0, t))
        deck: list[str] = []
        while t < end:
            if not deck:
                deck = list(rng.permutation(list(self.kinds)))
            kind = str(deck.pop())
            u = lambda r: float(rng.uniform(*r))  # noqa: E731
            sign = 1.0 if rng.random() < 0.5 else -1.0
            if kind in ("vx", "vy"):
                v = sign * u(self.speed)
                cmd = (v, 0.0, 0.0) if kind == "vx" else (0.0, v, 0.0)
                seg = Segment(kind, t, t + u(self.move_time), cmd=cmd)
            elif kind == "turn":
                seg = Segment(kind, t, t + u(self.turn_time), cmd=(0.0, 0.0, sign * u(self.yaw_rate)))
            elif kind == "push":
                a = float(rng.uniform(-math.pi, math.pi))
                f = u(self.push_force)
                seg = Segment(kind, t, t + u(self.push_time), force=(f * math.cos(a), f * math.sin(a), 0.0))
            else:
                seg = Segment("rest", t, t + u(self.rest_time))
            if seg.t1 > end:
                break
            out.append(seg)
            t = seg.t1
            if kind != "rest":
                t1 = min(t + u(self.settle), end)
                out.append(Segment("rest", t, t1))
                t = t1
        if t < self.duration:
            out.append(Segment("rest", t, self.duration))
        merged: list[Segment] = []
        for s in out:  # one rest segment between two blocks
            if merged and s.kind == "rest" and merged[-1].kind == "rest":
                merged[-1] = Segment("rest", merged[-1].t0, s.t1)
            else:
                merged.append(s)
        return merged

    def at(self, t: float) -> Segment:
        """The segment running at time ``t`` [s] (the last one after the end)."""
        segs = self.segments()
        for s in segs:
            if s.t0 <= t < s.t1:
                return s
        return segs[-1]

    def command(self, t: float) -> np.ndarray:
        """(vx [m/s], vy [m/s], wz [rad/s]) commanded at ``t``, heading frame."""
        return np.asarray(self.at(t).cmd, float)

    def force(self, t: float) -> np.ndarray:
        """Push force [N] on the torso's centre of mass at ``t``, world frame."""
        return np.asarray(self.at(t).force, float)

    def to_json(self) -> dict:
        return {
            "seed": int(self.seed),
            "duration_s": float(self.duration),
            "yaw_accel": self.yaw_accel,
            "segments": [s.to_json() for s in self.segments()],
        }


SCRIPTS: dict[str, dict] = {
    "mixed": {},
    # turns of 1.5-2 rad/s for 1-1.5 s, ramped at 20 rad/s^2, with 0.6-1 s between them
    "spin": {
        "kinds": ("turn",),
        "yaw_rate": (1.5, 2.0),
        "turn_time": (1.0, 1.5),
        "settle": (0.6, 1.0),
        "yaw_accel": 20.0,
    },
}
