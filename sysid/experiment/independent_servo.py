"""Servo + pendulum logs from a generator that shares no code with the servo fit's simulation or emulator.

The servo fit (:mod:`sysid.fit.servo_sim`) and the emulator (:mod:`sysid.experiment.servo`, on
:class:`tribology.servo_bench.ServoBench`) share the rotor step, the effect laws and the firmware law.
This module writes each of them again from the physics and from BAM's description of a Dynamixel in
voltage (PWM) control (docs/servo-gains.md), so that a diagnosis tested on its logs is tested on
physics it does not share:

- firmware, once per tick ``1/firmware_hz`` [s]: ``duty = clip(kp*error_gain*(goal - q), -max_duty,
  max_duty)`` on the angle at the tick, held over the tick; the bridge applies ``V = duty*supply``
  while the torque is enabled and opens (no current, no back-EMF torque) while it is disabled;
- motor (no inductance): current ``i = (V - kt*w)/R``, torque ``kt*i``;
- arm: a point mass ``mass`` [kg] at ``length`` [m], 0 = hanging down, gravity torque ``-m*g*l*sin(q)``;
  ``(J + m*l^2)*dw/dt = kt*i - Dv*w - F*sign(w) - m*g*l*sin(q)``;
- dry friction ``F`` [N m]: ``Dc``; with ``Ds``, ``ws`` (Stribeck) ``Dc + (Ds - Dc)*exp(-(w/ws)^2)``; with
  ``Kl`` (load-dependent) plus ``Kl*|kt*V/R|`` (the drive torque before the back-EMF, as the vocabulary's
  ``load_dependent_friction`` defines it); with ``Db`` (back-drive asymmetry) plus ``Db`` while that drive
  torque opposes the motion;
- integration: classical fourth-order Runge-Kutta at steps of at most ``max_step`` (0.1 ms) with the friction's sign
  frozen over a step; a step over which the speed changes sign is cut at the reversal (linear in the
  speed), where the stick rule decides: the arm stays at rest while the torque that would move it,
  ``|kt*V/R + gravity|``, does not exceed the friction at rest (``F`` at ``w = 0``), and starts sliding the
  way that torque pushes once it does;
- host: samples every ``host_dt`` [s] with a uniform jitter of ``host_jitter`` [s]; each sample reads the
  angle (whole encoder counts, wrapped to one turn) and the speed (the true speed plus Gaussian noise
  ``speed_noise`` [rad/s]) and writes the goal, which the firmware takes from its next tick.

The goal trajectories are BAM's (bam/trajectory.py, 6 s each; as docs/fitting.md describes them).
:func:`independent_servo_log` returns the log as a BAM JSON object (what the project's reader,
:mod:`sysid.recording.bam_json`, reads from Rhoban's real logs); :func:`write_independent_servo_log`
writes it.
"""

from __future__ import annotations

import json
import math
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

GENERATOR = "sysid.experiment.independent_servo"
G = 9.81  # m/s^2
# the keys of a concealed effect and the vocabulary's name of the law they describe
EFFECT_KEYS = {"Ds": "stribeck", "ws": "stribeck", "Kl": "load_dependent_friction", "Db": "backdrive_asymmetry"}


@dataclass(frozen=True)
class Firmware:
    """A servo family's position loop as BAM measured it (docs/servo-gains.md): duty per rad per kp unit,
    the duty limit, the nominal supply [V], encoder counts per turn."""

    error_gain: float
    max_duty: float
    supply: float
    counts: int


# written from BAM's actuator constants (bam/dynamixel/actuator.py): MX's 0.158 from an oscilloscope; the
# XL330's from its encoder (4096 counts), its kp divisor (256) and its PWM limit (885 counts = duty 1)
FAMILIES = {
    "mx64": Firmware(0.158, 0.9625, 15.0, 4096),
    "xl330": Firmware(4096 / (2.0 * math.pi) / (256.0 * 885.0), 1.0, 7.4, 4096),
}


@dataclass
class Pendulum:
    """The servo and its arm, SI units: motor kt [N m/A], R [ohm]; J [kg m^2] the servo's own inertia at the
    output; Dc [N m], Dv [N m s/rad]; optional Ds [N m], ws [rad/s] (Stribeck), Kl [1] (load-dependent),
    Db [N m] (back-drive asymmetry); the arm's point mass [kg] at length [m]."""

    kt: float = 1.6
    R: float = 2.0
    J: float = 0.005
    Dc: float = 0.05
    Dv: float = 0.01
    mass: float = 0.5
    length: float = 0.15
    extra: dict[str, float] = field(default_factory=dict)  # Ds, ws, Kl, Db

    @property
    def inertia(self) -> float:
        """Total inertia about the axis [kg m^2]."""
        return self.J + self.mass * self.length**2

    @property
    def mgl(self) -> float:
        """Peak gravity torque [N m] (arm horizontal)."""
        return self.mass * G * self.length

    def friction(self, w: float, drive: float, direction: float) -> float:
        """Dry friction magnitude [N m] at speed ``w`` [rad/s] for motion (or a push) of sign ``direction``, with
        the drive torque ``drive`` = kt*V/R [N m] (back-driven when it opposes ``direction``)."""
        x = self.extra
        F = self.Dc
        if "Ds" in x:
            F += (x["Ds"] - self.Dc) * math.exp(-((w / x["ws"]) ** 2))
        if "Kl" in x:
            F += x["Kl"] * abs(drive)
        if "Db" in x and drive * direction < 0.0:
            F += x["Db"]
        return F


def _accel(p: Pendulum, q: float, w: float, volts: float, enabled: bool, sign: float) -> float:
    """dw/dt [rad/s^2] while sliding in the direction ``sign`` (the friction's direction, frozen over a step)."""
    drive = p.kt * volts / p.R if enabled else 0.0
    emf = p.kt * p.kt / p.R * w if enabled else 0.0
    dry = sign * p.friction(w, drive, sign)
    return (drive - emf - p.Dv * w - dry - p.mgl * math.sin(q)) / p.inertia


def _rk4(p: Pendulum, q: float, w: float, dt: float, volts: float, enabled: bool, sign: float) -> tuple[float, float]:
    """One classical Runge-Kutta step of (q, w) over ``dt`` [s] with the friction's direction frozen."""
    k1q, k1w = w, _accel(p, q, w, volts, enabled, sign)
    k2q, k2w = w + 0.5 * dt * k1w, _accel(p, q + 0.5 * dt * k1q, w + 0.5 * dt * k1w, volts, enabled, sign)
    k3q, k3w = w + 0.5 * dt * k2w, _accel(p, q + 0.5 * dt * k2q, w + 0.5 * dt * k2w, volts, enabled, sign)
    k4q, k4w = w + dt * k3w, _accel(p, q + dt * k3q, w + dt * k3w, volts, enabled, sign)
    return q + dt / 6.0 * (k1q + 2 * k2q + 2 * k3q + k4q), w + dt / 6.0 * (k1w + 2 * k2w + 2 * k3w + k4w)


def _from_rest(p: Pendulum, q: float, dt: float, volts: float, enabled: bool) -> tuple[float, float]:
    """(q, w) after ``dt`` from rest at ``q``: held while the friction at rest holds the push, else sliding."""
    drive = p.kt * volts / p.R if enabled else 0.0
    push = drive - p.mgl * math.sin(q)
    sign = math.copysign(1.0, push)
    if abs(push) <= p.friction(0.0, drive, sign):
        return q, 0.0
    q1, w1 = _rk4(p, q, 0.0, dt, volts, enabled, sign)
    return (q1, w1) if w1 * sign > 0.0 else (q, 0.0)


def step(p: Pendulum, q: float, w: float, dt: float, volts: float, enabled: bool) -> tuple[float, float]:
    """(q, w) after ``dt`` [s] at the bridge voltage ``volts`` [V]: the stick rule at rest, RK4 while sliding,
    a step that reverses the speed cut at the reversal."""
    if w == 0.0:
        return _from_rest(p, q, dt, volts, enabled)
    sign = math.copysign(1.0, w)
    q1, w1 = _rk4(p, q, w, dt, volts, enabled, sign)
    if w1 * sign > 0.0:
        return q1, w1
    frac = w / (w - w1)  # the reversal, linear in the speed over the step
    qr, _ = _rk4(p, q, w, frac * dt, volts, enabled, sign)
    return _from_rest(p, qr, (1.0 - frac) * dt, volts, enabled)


def _smooth(t: float, t0: float, t1: float, x0: float, x1: float) -> float:
    s = min(max((t - t0) / (t1 - t0), 0.0), 1.0)
    return x0 + (x1 - x0) * (3.0 * s * s - 2.0 * s * s * s)


TRAJECTORIES: dict[str, Callable[[float], tuple[float, bool]]] = {
    # (goal [rad], torque enabled) at t [s], as BAM's recorder defines them
    "lift_and_drop": lambda t: (_smooth(t, 0.0, 2.0, 0.0, -math.pi / 2), t < 2.0),
    "sin_sin": lambda t: (math.pi / 2 * math.sin(t) + 0.5 * math.sin(5.0 * t) * math.sin(2.0 * t), True),
    "up_and_down": lambda t: (
        _smooth(t, 0.0, 3.0, 0.0, math.pi / 2) if t < 3.0 else _smooth(t, 3.0, 6.0, math.pi / 2, 0.4 * math.pi),
        True,
    ),
    "sin_time_square": lambda t: (math.sin(t * t), True),
    "nothing": lambda t: (0.0, False),
}


@dataclass
class Trace:
    """The simulated run at the firmware ticks: times [s], angle [rad], speed [rad/s], duty, enable."""

    t: np.ndarray
    q: np.ndarray
    w: np.ndarray
    duty: np.ndarray
    enable: np.ndarray


def simulate(
    p: Pendulum,
    firmware: Firmware,
    kp: float,
    goal_at: Callable[[float], tuple[float, bool]],
    duration: float,
    firmware_hz: float = 1000.0,
    max_step: float = 1e-4,
    q0: float = 0.0,
    w0: float = 0.0,
    supply: float | None = None,
    goal_times: np.ndarray | None = None,
) -> Trace:
    """The closed loop over ``duration`` [s]: the firmware reads the angle each tick and holds its duty for the
    tick. The goal is ``goal_at`` taken at the host's writes ``goal_times`` [s] (held from the next tick on),
    or at every tick when None."""
    h = 1.0 / firmware_hz
    substeps = max(1, math.ceil(h / max_step - 1e-9))
    n = int(math.floor(duration / h + 1e-9)) + 1
    vin = firmware.supply if supply is None else supply
    t = np.arange(n) * h
    q, w = np.empty(n), np.empty(n)
    duty, enable = np.zeros(n), np.zeros(n)
    q[0], w[0] = q0, w0
    written, k_write = goal_at(0.0), 0
    for k in range(n):
        if goal_times is None:
            written = goal_at(t[k])
        else:
            while k_write < goal_times.size and goal_times[k_write] <= t[k] + 1e-12:
                written = goal_at(float(goal_times[k_write]))
                k_write += 1
        goal, on = written
        d = max(-firmware.max_duty, min(firmware.max_duty, kp * firmware.error_gain * (goal - q[k]))) if on else 0.0
        duty[k], enable[k] = d, float(on)
        if k + 1 < n:
            qq, ww = q[k], w[k]
            for _ in range(substeps):
                qq, ww = step(p, qq, ww, h / substeps, d * vin, on)
            q[k + 1], w[k + 1] = qq, ww
    return Trace(t, q, w, duty, enable)


def _host_times(duration: float, host_dt: float, host_jitter: float, rng: np.random.Generator) -> np.ndarray:
    """Sample times [s]: every ``host_dt`` with a uniform jitter of +-``host_jitter``, increasing, within the run."""
    nominal = np.arange(0.0, duration - host_dt, host_dt)
    times = nominal + rng.uniform(-host_jitter, host_jitter, nominal.size) * (nominal > 0)
    return np.maximum.accumulate(np.clip(times, 0.0, duration)) + 1e-9 * np.arange(nominal.size)


def independent_servo_log(
    truth: Mapping[str, float],
    family: str = "mx64",
    kp: float = 32.0,
    trajectory: str = "lift_and_drop",
    mass: float = 0.5,
    length: float = 0.15,
    duration: float = 6.0,
    firmware_hz: float = 1000.0,
    max_step: float = 1e-4,
    host_dt: float = 0.005,
    host_jitter: float = 0.0005,
    speed_noise: float = 0.01,
    seed: int = 0,
) -> dict[str, Any]:
    """One run as a BAM JSON object (``entries`` and BAM's metadata, plus ``truth``, ``generator``, ``seed``,
    ``firmware_hz``). ``truth``: kt, R, J, Dc, Dv and optionally Ds, ws, Kl, Db (SI units, :class:`Pendulum`)."""
    if trajectory not in TRAJECTORIES:
        raise ValueError(f"unknown trajectory {trajectory!r}; choose from {', '.join(TRAJECTORIES)}")
    base = {"kt", "R", "J", "Dc", "Dv"}
    p = Pendulum(**{k: float(truth[k]) for k in base}, mass=mass, length=length)
    p.extra = {k: float(v) for k, v in truth.items() if k not in base}
    unknown = sorted(set(p.extra) - set(EFFECT_KEYS))
    if unknown:
        known = ", ".join(["kt", "R", "J", "Dc", "Dv", *EFFECT_KEYS])
        raise ValueError(f"unknown truth key(s) {', '.join(unknown)}; known: {known}")
    firmware = FAMILIES[family]
    rng = np.random.default_rng(seed)
    times = _host_times(duration, host_dt, host_jitter, rng)
    tr = simulate(p, firmware, kp, TRAJECTORIES[trajectory], duration, firmware_hz, max_step, goal_times=times)
    q = np.interp(times, tr.t, tr.q)
    w = np.interp(times, tr.t, tr.w)
    per_count = 2.0 * math.pi / firmware.counts
    counts = np.round(q / per_count)
    wrapped = (counts * per_count + math.pi) % (2.0 * math.pi) - math.pi
    speed = w + rng.normal(0.0, speed_noise, times.size)
    entries = []
    for k, tk in enumerate(times):
        goal, on = TRAJECTORIES[trajectory](float(tk))
        entries.append(
            {
                "timestamp": float(tk),
                "position": float(wrapped[k]),
                "speed": float(speed[k]),
                "goal_position": float(goal),
                "torque_enable": bool(on),
                "input_volts": firmware.supply,
                "temp": 30.0,
            }
        )
    return {
        "mass": mass,
        "length": length,
        "kp": float(kp),
        "vin": firmware.supply,
        "motor": family,
        "trajectory": trajectory,
        "synthetic": True,
        "generator": GENERATOR,
        "truth": {k: float(v) for k, v in truth.items()},
        "effects": sorted({EFFECT_KEYS[k] for k in p.extra}),
        "seed": seed,
        "firmware_hz": firmware_hz,
        "entries": entries,
    }


def write_independent_servo_log(path: str | Path, truth: Mapping[str, float], **kw: Any) -> Path:
    """Write :func:`independent_servo_log` (``kw`` its options) as a ``.json`` file; returns the path."""
    path = Path(path)
    path.write_text(json.dumps(independent_servo_log(truth, **kw)))
    return path
