"""A motor experiment as ``ballbot log`` runs it: the options checked into a plan (motors, torque profile,
limits, emulated motors), the plan's dry-run text, the run on a real bus or on emulated motors with a live
progress line, and the run's summary.

Messages name the command's options (``--motors``, ``--emulate-fault``, ...): they answer what was typed.
"""

from __future__ import annotations

import sys
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

import tribology
from sysid.can import protocol as P
from sysid.can.emulator import EmulatorConfig, FaultInjection
from sysid.experiment.profiles import make_experiment
from sysid.experiment.runner import (
    EMULATED_WATCHDOG_S,
    Limits,
    Runner,
    RunResult,
    describe_profile,
    open_bus,
    parse_motors,
    run_emulated,
)
from tribology.errors import BallbotError

ACK_FLAG = "--i-understand-motors-will-move"


@dataclass(frozen=True)
class ProfileOptions:
    """The torque profile asked for; None keeps the experiment's default (units of sysid.experiment.profiles).

    ``levels``: the hold levels as typed, comma-separated torques [N m].
    """

    experiment: str = "ramp"
    ramp_rate: float | None = None
    peak: float | None = None
    hold: float | None = None
    rest: float | None = None
    directions: str | None = None
    cycles: int | None = None
    lead: float | None = None
    levels: str | None = None
    amplitude: float | None = None
    offset: float | None = None
    f0: float | None = None
    f1: float | None = None
    duration: float | None = None

    def build(self):
        """The experiment object (``sysid.experiment.profiles``); BallbotError on bad options."""
        opts: dict[str, Any] = {
            "rate": self.ramp_rate,
            "peak": self.peak,
            "hold": self.hold,
            "rest": self.rest,
            "directions": self.directions,
            "cycles": self.cycles,
            "lead": self.lead,
            "amplitude": self.amplitude,
            "offset": self.offset,
            "f0": self.f0,
            "f1": self.f1,
            "duration": self.duration,
        }
        if self.levels:
            try:
                opts["levels"] = tuple(float(x) for x in self.levels.split(","))
            except ValueError:
                raise BallbotError(f"bad --levels {self.levels!r}; expected numbers like 0.05,0.15,-0.05") from None
        try:
            return make_experiment(self.experiment, **opts)
        except (ValueError, TypeError) as exc:
            raise BallbotError(f"bad experiment options: {exc}") from None


@dataclass(frozen=True)
class EmulatorOptions:
    """The emulated motors (``--interface virtual``): extra tribology effects by name, inertia J [kg m^2], Coulomb
    Dc [N m] and viscous Dv [N m s/rad] friction, other parameters as NAME=VALUE, faults as KIND@T[:VALUE][/MOTOR],
    the sensor noise seed and the velocity noise std qd_noise [rad/s] (None: the emulator's defaults)."""

    effect: tuple[str, ...] = ()
    J: float | None = None
    Dc: float | None = None
    Dv: float | None = None
    param: tuple[str, ...] = ()
    fault: tuple[str, ...] = ()
    seed: int = 0
    qd_noise: float | None = None

    def given(self) -> bool:
        """Whether a fault, a parameter, J, Dc or Dv was asked for (they need emulated motors)."""
        return bool(self.fault or self.param or any(v is not None for v in (self.J, self.Dc, self.Dv)))

    def config(self, motor_model: str, host_id: int) -> EmulatorConfig:
        """The emulator configuration; BallbotError naming the bad option."""
        rotor = self._rotor()
        values = {"J": self.J, "Dc": self.Dc, "Dv": self.Dv}
        overrides = {k: v for k, v in values.items() if v is not None and k in rotor.parameter_names()}
        for item in self.param:
            name, sep, value = item.partition("=")
            try:
                overrides[name.strip()] = float(value)
            except ValueError:
                sep = ""
            if not sep:
                raise BallbotError(f"bad --emulate-param {item!r}; expected NAME=VALUE")
        try:
            params = rotor.nominal(**overrides)
            faults = tuple(FaultInjection.parse(f) for f in self.fault)
        except (KeyError, ValueError) as exc:
            raise BallbotError(f"bad emulator option: {exc.args[0] if exc.args else exc}") from None
        noise = {} if self.qd_noise is None else {"qd_noise": self.qd_noise}
        return EmulatorConfig(
            motor_model=motor_model, rotor=rotor, params=params, faults=faults, seed=self.seed, host_id=host_id, **noise
        )

    def _rotor(self) -> tribology.RotorModel:
        """Coulomb + viscous + inertia, or those with the named extra effects."""
        if not self.effect:
            return tribology.CoulombViscous()
        unknown = [e for e in self.effect if e not in tribology.EFFECT_NAMES]
        if unknown:
            raise BallbotError(
                f"unknown --emulate-effect {', '.join(unknown)}; choose from {', '.join(tribology.EFFECT_NAMES)}"
            )
        try:
            return tribology.ComposedModel([tribology.effect_by_name(e) for e in self.effect])
        except ValueError as exc:
            raise BallbotError(f"bad --emulate-effect: {exc}") from None


@dataclass(frozen=True)
class MotorLogOptions:
    """A motor experiment as asked for: the bus (interface, channel, bitrate [bit/s], motor CAN ids as typed,
    motor model, host id, set zero, the moving-motors acknowledgement), the poll rate [Hz] (None: 500), the hard
    limits (N m, rad/s, degC; watchdog [s], None: the bus's default), the profile and the emulated motors."""

    motors: str | None = None
    interface: str = "virtual"
    channel: str | None = None
    bitrate: int = 1_000_000
    model: str = "rs05"
    host_id: int = P.DEFAULT_HOST_ID
    set_zero: bool = False
    ack: bool = False
    rate: float | None = None
    max_torque: float = Limits.max_torque
    max_speed: float = Limits.max_speed
    max_temp: float = Limits.max_temp_c
    watchdog: float | None = None
    profile: ProfileOptions = ProfileOptions()
    emulator: EmulatorOptions = EmulatorOptions()

    @property
    def emulated(self) -> bool:
        return self.interface == "virtual"


@dataclass(frozen=True)
class MotorLogPlan:
    """A checked motor experiment: the motor ids, the experiment and its torque profile [N m per sample] at
    ``rate_hz``, the limits, and the emulator configuration (None on a real bus)."""

    options: MotorLogOptions
    motors: list[int]
    experiment: Any
    rate_hz: float
    limits: Limits
    profile: np.ndarray
    emulator: EmulatorConfig | None

    def describe(self) -> str:
        """The dry-run text: the plan with its torque every 0.5 s, the emulated motors, and that nothing was sent."""
        lines = [describe_profile(self.profile, self.rate_hz, self.motors, self.limits, self.experiment.describe())]
        if self.emulator is not None:
            faults = ", ".join(f"{f.kind}@{f.at:g}" for f in self.emulator.faults) or "none"
            lines.append(
                f"emulated motors: {self.emulator.rotor.name} {self.emulator.motor_params(self.motors[0])}, "
                f"faults: {faults}"
            )
        lines.append("dry run: no frames sent")
        return "\n".join(lines)

    def check_bus(self) -> None:
        """Refuse real motors without the acknowledgement or without a channel."""
        o = self.options
        if not o.emulated and not o.ack:
            raise BallbotError(f"refusing to drive real motors on {o.interface} without {ACK_FLAG}")
        if not o.emulated and not o.channel:
            raise BallbotError(f"--channel is required for --interface {o.interface}")

    def check_peak(self) -> None:
        """Refuse a profile beyond the torque limit before anything is opened."""
        peak = float(abs(self.profile).max())
        if peak > self.limits.max_torque:
            raise BallbotError(
                f"the planned profile reaches {peak:g} N m, above --max-torque {self.limits.max_torque:g}"
            )


def plan_motor_log(o: MotorLogOptions) -> MotorLogPlan:
    """Check the options and build the plan; BallbotError (one line) on the first bad option."""
    if not o.motors:
        raise BallbotError(f"--motors is required for --experiment {o.profile.experiment} (e.g. --motors 1,2,3)")
    rate = 500.0 if o.rate is None else o.rate
    motors = parse_motors(o.motors)
    experiment = o.profile.build()
    if not 1.0 <= rate <= 2000.0:
        raise BallbotError(f"--rate {rate:g} Hz outside 1..2000 Hz")
    watchdog = o.watchdog
    if watchdog is None:
        watchdog = EMULATED_WATCHDOG_S if o.emulated else Limits.watchdog_s
    limits = Limits(o.max_torque, o.max_speed, o.max_temp, watchdog)
    limits.check(P.scale_for(o.model))
    profile = experiment.profile(rate)
    if not o.emulated and o.emulator.given():
        raise BallbotError("--emulate-* options apply only to --interface virtual")
    config = o.emulator.config(o.model, o.host_id) if o.emulated else None
    if config is not None:
        _check_faults(config, len(profile) / rate, motors, o.motors)
    return MotorLogPlan(o, motors, experiment, rate, limits, profile, config)


def _check_faults(config: EmulatorConfig, duration: float, motors: list[int], motors_text: str) -> None:
    """Refuse a fault that would never be injected: after the end (``duration`` [s]) or on a motor not run."""
    late = [f for f in config.faults if f.at >= duration]
    if late:
        raise BallbotError(
            f"--emulate-fault {late[0].kind}@{late[0].at:g}: the experiment ends at {duration:.3g} s, "
            "so the fault would never be injected"
        )
    absent = sorted({f.motor for f in config.faults if f.motor is not None and f.motor not in motors})
    if absent:
        raise BallbotError(
            f"--emulate-fault names motor(s) {', '.join(map(str, absent))}, which --motors "
            f"{motors_text} does not run; the fault would never be injected"
        )


class RunProgress:
    """Live progress line on stderr: carriage-return updates on a terminal, a line every 2 s otherwise."""

    def __init__(self) -> None:
        self.tty = sys.stderr.isatty()
        self.next_line = 0.0

    def __call__(self, s: dict) -> None:
        text = (
            f"elapsed {s['elapsed']:6.1f}/{s['duration']:.1f} s  frames/s {s['frames_per_s']:6.0f}  "
            f"drops {s['drops']}  max|qd| {s['max_abs_qd']:.2f} rad/s"
        )
        if self.tty:
            sys.stderr.write("\r" + text)
            sys.stderr.flush()
        elif s["elapsed"] >= self.next_line:
            sys.stderr.write(text + "\n")
            self.next_line = s["elapsed"] + 2.0

    def end(self) -> None:
        if self.tty:
            sys.stderr.write("\n")


def run_motor_log(
    plan: MotorLogPlan, out: Path, note: str, command_line: str, progress: RunProgress | None
) -> RunResult:
    """Run the plan into ``out`` (MCAP) on emulated motors or on the real bus (closed afterwards); the note and the
    command line go into the recording's metadata. HardwareError after an abort (motors stopped, file closed)."""
    if plan.emulator is None:
        return _run_real_bus(plan, out, note, command_line, progress)
    try:
        return run_emulated(
            out,
            plan.motors,
            plan.experiment,
            plan.rate_hz,
            plan.emulator,
            plan.limits,
            note,
            progress,
            extra_metadata={"command_line": command_line},
        )
    finally:
        if progress:
            progress.end()


def _run_real_bus(
    plan: MotorLogPlan, out: Path, note: str, command_line: str, progress: RunProgress | None
) -> RunResult:
    o = plan.options
    meta = {
        "interface": o.interface,
        "channel": o.channel,
        "emulated": False,
        "experiment": plan.experiment.describe(),
        "note": note,
        "command_line": command_line,
    }
    bus = open_bus(o.interface, o.channel, o.bitrate)
    try:
        runner = Runner(
            bus,
            plan.motors,
            plan.profile,
            rate_hz=plan.rate_hz,
            motor_model=o.model,
            limits=plan.limits,
            host_id=o.host_id,
            set_zero=o.set_zero,
            progress=progress,
        )
        return runner.run(out, meta)
    finally:
        bus.shutdown()
        if progress:
            progress.end()


def run_summary(plan: MotorLogPlan, result: RunResult, out: Path) -> str:
    """One line: motors x cycles (duration) -> file, lost and late replies, loop period p50/p99 [ms], max |qd|."""
    return (
        f"{len(plan.motors)} motor(s) x {result.cycles} cycles ({result.duration_s:.1f} s) -> {out}: "
        f"{result.lost} lost, {result.drops} late, loop period p50 {result.period_p50_s * 1e3:.3f} ms "
        f"p99 {result.period_p99_s * 1e3:.3f} ms, max |qd| {result.max_abs_qd:.2f} rad/s"
    )
