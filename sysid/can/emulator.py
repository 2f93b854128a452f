"""RobStride-speaking emulated motors on python-can's ``virtual`` interface.

Each :class:`EmulatedMotor` wraps a :class:`tribology.BenchSimulator` (any
:class:`tribology.RotorModel` with its parameter dict, so extra effects such as
Stribeck friction, cogging or a command delay work unchanged). Physics runs in
wall-clock time, lazily: when a frame arrives, the rotor is integrated from the
previous frame's time to now under the torque in force, then the frame is
handled. Replies carry the protocol's quantisation (u16 fields, the +-4*pi
wrapped angle, temperature in 0.1 degC) and are stamped with the emulated
device clock (seconds since the emulator started; the virtual bus is opened
with ``preserve_timestamps=True`` so the host sees that stamp as device time).

Fault injection (:class:`FaultInjection`, times in seconds after the emulator
starts): ``overtemp`` (the winding temperature jumps above the motor's
over-temperature threshold, so the fault bit comes from the thermal model),
``encoder`` (magnetic encoder fault bit, readings frozen), ``drop`` (replies are
lost for ``value`` seconds, default for good) and ``latency`` (replies are
delayed by ``value`` seconds, default 20 ms). A faulted motor goes to reset
mode and applies no torque until a stop frame with "clear faults".
"""

from __future__ import annotations

import heapq
import math
import threading
import time
from collections.abc import Iterable, Mapping
from dataclasses import dataclass, field

import can
import numpy as np

from sysid.can import protocol as P
from tribology import BenchSimulator, CoulombViscous, RotorModel, SensorSpec, ThermalSpec

FAULT_KINDS = ("overtemp", "encoder", "drop", "latency")
VALUED_FAULTS = ("drop", "latency")  # the kinds whose KIND@T:VALUE has a VALUE


@dataclass(frozen=True)
class FaultInjection:
    """One injected fault: ``kind`` starting ``at`` seconds after the emulator starts.

    ``value``: drop -> duration [s] (None = for good); latency -> added reply
    delay [s] (default 0.02); unused otherwise. ``motor``: id, or None for all.
    """

    kind: str
    at: float
    value: float | None = None
    motor: int | None = None

    def __post_init__(self) -> None:
        if self.kind not in FAULT_KINDS:
            raise ValueError(f"unknown fault {self.kind!r}; choose from {', '.join(FAULT_KINDS)}")
        if not math.isfinite(self.at) or self.at < 0:
            raise ValueError(f"fault time must be >= 0 s, got {self.at}")
        if self.value is not None and (not math.isfinite(self.value) or self.value < 0):
            raise ValueError(f"fault value must be >= 0, got {self.value}")
        if self.value == 0:
            raise ValueError(
                f"{self.kind}@{self.at:g}:0 does nothing; give a positive VALUE (or none for drop: for good)"
            )
        if self.value is not None and self.kind not in VALUED_FAULTS:
            raise ValueError(
                f"{self.kind} takes no VALUE (got {self.value:g}); VALUE is the duration [s] of drop "
                "and the added delay [s] of latency"
            )

    @classmethod
    def parse(cls, text: str) -> FaultInjection:
        """Parse ``KIND@T[:VALUE][/MOTOR]``, e.g. ``overtemp@1.5``, ``drop@2:0.5/3``, ``latency@1:0.03``."""
        try:
            rest, _, motor = text.partition("/")
            kind, _, when = rest.partition("@")
            at, _, value = when.partition(":")
            return cls(kind.strip(), float(at), float(value) if value else None, int(motor) if motor else None)
        except ValueError as exc:
            raise ValueError(f"bad fault spec {text!r} ({exc}); expected KIND@T[:VALUE][/MOTOR]") from None

    def applies_to(self, motor_id: int) -> bool:
        return self.motor is None or self.motor == motor_id


@dataclass
class EmulatorConfig:
    """Physics and sensor settings shared by the emulated motors (SI units).

    ``params`` defaults to the rotor model's nominal values; ``per_motor``
    overrides parameters per motor id. ``substeps`` counts internal steps per
    2 ms (500 Hz) of simulated time.
    """

    motor_model: str = "rs05"
    rotor: RotorModel = field(default_factory=CoulombViscous)
    params: Mapping[str, float] | None = None
    per_motor: Mapping[int, Mapping[str, float]] = field(default_factory=dict)
    faults: tuple[FaultInjection, ...] = ()
    seed: int = 0
    substeps: int = 10
    qd_noise: float = 0.02
    tau_noise: float = 0.005
    ambient_c: float = 25.0
    overtemp_c: float = 100.0
    drop_prob: float = 0.0
    vbus: float = 24.0
    host_id: int = P.DEFAULT_HOST_ID

    def motor_params(self, motor_id: int) -> dict[str, float]:
        base = dict(self.rotor.nominal() if self.params is None else self.params)
        base.update(self.per_motor.get(motor_id, {}))
        return self.rotor.check(base)

    def describe(self, motors: Iterable[int]) -> dict:
        """JSON-ready description (the emulator's truth) for recording metadata."""
        return {
            "rotor": self.rotor.name,
            "motor_model": self.motor_model,
            "params": {str(m): self.motor_params(m) for m in motors},
            "faults": [f.__dict__ for f in self.faults],
            "seed": self.seed,
            "substeps": self.substeps,
            "qd_noise": self.qd_noise,
            "tau_noise": self.tau_noise,
            "ambient_c": self.ambient_c,
            "overtemp_c": self.overtemp_c,
            "drop_prob": self.drop_prob,
        }


class EmulatedMotor:
    """One RobStride motor: protocol state machine + bench physics."""

    def __init__(self, motor_id: int, config: EmulatorConfig, clock0: float):
        self.id = motor_id
        self.cfg = config
        self.scale = P.scale_for(config.motor_model)
        sensor = SensorSpec(
            rate_hz=500.0,
            qd_range=self.scale.velocity_max,
            tau_range=self.scale.torque_max,
            qd_noise=config.qd_noise,
            tau_noise=config.tau_noise,
        )
        thermal = ThermalSpec(ambient_c=config.ambient_c)
        self.sim = BenchSimulator(
            config.rotor, config.motor_params(motor_id), sensor=sensor, thermal=thermal, substeps=config.substeps
        )
        self.rng = np.random.default_rng([config.seed, motor_id])
        self.faults_planned = [f for f in config.faults if f.applies_to(motor_id)]
        self.clock0 = clock0
        self.last_wall = clock0
        self.mode = P.Mode.RESET
        self.faults = 0
        self.zero = 0.0
        self.params: dict[str, float] = {
            "run_mode": 0.0,
            "iq_ref": 0.0,
            "limit_torque": self.scale.torque_max,
            "limit_spd": self.scale.velocity_max,
            "limit_cur": self.scale.iq_max,
        }
        self._overtemp_fired = False
        self._frozen: tuple[float, float, float, float] | None = None
        self._z = np.empty(0)
        self._z_i = 0
        self.replies_dropped = 0

    # -- physics ---------------------------------------------------------------------
    def advance_to(self, wall: float) -> None:
        """Integrate the rotor up to wall-clock time ``wall`` [s, perf_counter]."""
        dt = wall - self.last_wall
        if dt > 0:
            self.sim.advance(dt)
            self.last_wall = wall
        self._update_faults()

    def elapsed(self) -> float:
        """Emulated time since the emulator started [s]."""
        return self.sim.t

    def _active(self, kind: str) -> FaultInjection | None:
        now = self.elapsed()
        for f in self.faults_planned:
            if f.kind == kind and now >= f.at:
                if kind == "drop" and f.value is not None and now >= f.at + f.value:
                    continue
                return f
        return None

    def _update_faults(self) -> None:
        if not self._overtemp_fired and self._active("overtemp"):
            self._overtemp_fired = True
            self.sim.temp_c = self.cfg.overtemp_c + 5.0
        new = 0
        if self.sim.temp_c >= self.cfg.overtemp_c:
            new |= P.Fault.OVERTEMPERATURE
        if self._active("encoder"):
            new |= P.Fault.ENCODER
        if new & ~self.faults:
            self.faults |= new
            self._go_reset()

    def _go_reset(self) -> None:
        self.mode = P.Mode.RESET
        self.sim.command(0.0)

    def _noise(self) -> float:
        """Next standard-normal sample (drawn 4096 at a time: numpy scalar draws cost ~10 us each)."""
        if self._z_i >= self._z.size:
            self._z = self.rng.standard_normal(4096)
            self._z_i = 0
        z = self._z[self._z_i]
        self._z_i += 1
        return float(z)

    def _reading(self) -> tuple[float, float, float, float]:
        """(q, qd, tau, temp) before the u16 encoding, which does the quantisation.

        Same noise model as :class:`tribology.SensorSpec` (Gaussian on qd and
        tau); the protocol codec then rounds to the RobStride u16 grid and 0.1 degC.
        """
        s = self.sim
        if self.faults & P.Fault.ENCODER:
            if self._frozen is None:
                self._frozen = (s.q, s.qd, s.tau_applied, s.temp_c)
            q, qd, tau, _ = self._frozen
            return q, qd, tau, s.temp_c
        self._frozen = None
        spec = s.sensor
        qd = s.qd + (spec.qd_noise * self._noise() if spec.qd_noise else 0.0)
        tau = s.tau_applied + (spec.tau_noise * self._noise() if spec.tau_noise else 0.0)
        q = s.q + (spec.q_noise * self._noise() if spec.q_noise else 0.0)
        return q, qd, tau, s.temp_c

    def feedback(self) -> can.Message:
        q, qd, tau, temp = self._reading()
        return P.encode_feedback(
            self.id,
            self.scale,
            q - self.zero,
            qd,
            tau,
            temp,
            mode=int(self.mode),
            faults=int(self.faults),
            host_id=self.cfg.host_id,
            timestamp=self.elapsed(),
        )

    # -- protocol --------------------------------------------------------------------
    def handle(self, msg: can.Message) -> can.Message | None:
        """Apply one host frame (already advanced to its arrival time); return the reply, if any."""
        comm, _, _ = P.split_id(msg.arbitration_id)
        if comm == P.CommType.OPERATION_CONTROL:
            cmd = P.decode_operation_control(msg, self.scale)
            tau = 0.0
            if self.mode == P.Mode.RUN and int(self.params["run_mode"]) == P.RunMode.OPERATION_CONTROL:
                q, qd = self.sim.q - self.zero, self.sim.qd
                tau = cmd.kd * (cmd.velocity - qd) + cmd.kp * (cmd.angle - q) + cmd.torque
                lim = min(self.params["limit_torque"], self.scale.torque_max)
                tau = max(-lim, min(lim, tau))
            reply = self.feedback()
            self.sim.command(tau)
            return reply
        if comm == P.CommType.ENABLE:
            if not self.faults:
                self.mode = P.Mode.RUN
            return self.feedback()
        if comm == P.CommType.STOP:
            self._go_reset()
            if msg.data and msg.data[0] == 1:
                self.faults = 0
                self._update_faults()  # a condition still present latches again
            return self.feedback()
        if comm == P.CommType.SET_ZERO:
            if msg.data and msg.data[0] == 1:
                self.zero = self.sim.q
            return self.feedback()
        if comm == P.CommType.PARAM_READ:
            try:
                req = P.decode_param(msg, from_motor=False)
            except ValueError:
                return None
            return P.encode_param_reply(
                self.id, req.index, self._param_value(req.name), host_id=self.cfg.host_id, timestamp=self.elapsed()
            )
        if comm == P.CommType.PARAM_WRITE:
            try:
                req = P.decode_param(msg, from_motor=False)
            except ValueError:
                return None
            if req.name in self.params:
                self.params[req.name] = float(req.value)
            return self.feedback()
        return None

    def _param_value(self, name: str) -> float:
        if name == "mechPos":
            return self.sim.q - self.zero
        if name == "mechVel":
            return self.sim.qd
        if name == "VBUS":
            return self.cfg.vbus
        return self.params.get(name, 0.0)

    def reply_delay(self) -> float | None:
        """Extra delay of the next reply [s]; None means the reply is lost."""
        if self._active("drop") or (self.cfg.drop_prob and self.rng.random() < self.cfg.drop_prob):
            self.replies_dropped += 1
            return None
        lat = self._active("latency")
        if lat is not None:
            return 0.02 if lat.value is None else lat.value
        return 0.0


class MotorEmulator:
    """Several emulated motors answering on one python-can virtual channel (a thread).

    Use as a context manager::

        with MotorEmulator("bench", [1, 2, 3], EmulatorConfig()) as emu:
            ...  # talk to the motors with can.Bus(interface="virtual", channel="bench")
    """

    def __init__(self, channel: str, motor_ids: Iterable[int], config: EmulatorConfig | None = None):
        self.channel = channel
        self.config = config or EmulatorConfig()
        ids = list(motor_ids)
        if not ids or len(set(ids)) != len(ids):
            raise ValueError(f"emulated motor ids must be distinct and non-empty, got {ids}")
        self.motor_ids = ids
        self.motors: dict[int, EmulatedMotor] = {}
        self.rx_frames = 0
        self.tx_frames = 0
        self.errors: list[str] = []
        self._bus: can.BusABC | None = None
        self._thread: threading.Thread | None = None
        self._running = threading.Event()
        self._pending: list[tuple[float, int, can.Message]] = []
        self._seq = 0

    def start(self) -> MotorEmulator:
        clock0 = time.perf_counter()
        self.motors = {m: EmulatedMotor(m, self.config, clock0) for m in self.motor_ids}
        self._bus = can.Bus(interface="virtual", channel=self.channel, preserve_timestamps=True)
        self._running.set()
        self._thread = threading.Thread(target=self._loop, name=f"robstride-emulator-{self.channel}", daemon=True)
        self._thread.start()
        return self

    def stop(self) -> None:
        self._running.clear()
        if self._thread is not None:
            self._thread.join(timeout=2.0)
            self._thread = None
        if self._bus is not None:
            self._bus.shutdown()
            self._bus = None

    def __enter__(self) -> MotorEmulator:
        return self.start()

    def __exit__(self, *exc) -> None:
        self.stop()

    def _loop(self) -> None:
        bus = self._bus
        assert bus is not None
        while self._running.is_set():
            timeout = 0.05
            if self._pending:
                timeout = max(0.0, min(timeout, self._pending[0][0] - time.perf_counter()))
            msg = bus.recv(timeout)
            now = time.perf_counter()
            if msg is not None and msg.is_extended_id:
                self.rx_frames += 1
                self._dispatch(msg, now)
            while self._pending and self._pending[0][0] <= time.perf_counter():
                _, _, reply = heapq.heappop(self._pending)
                self._send(bus, reply)

    def _dispatch(self, msg: can.Message, now: float) -> None:
        comm, _, target = P.split_id(msg.arbitration_id)
        motor = self.motors.get(target)
        if motor is None or comm == P.CommType.FEEDBACK:
            return  # another node's frame, or a motor->host frame
        try:
            motor.advance_to(now)
            reply = motor.handle(msg)
        except Exception as exc:  # keep the bus alive; the host sees a missing reply
            self.errors.append(f"motor {target}: {type(exc).__name__}: {exc}")
            return
        if reply is None:
            return
        delay = motor.reply_delay()
        if delay is None:
            return
        if delay > 0:
            self._seq += 1
            heapq.heappush(self._pending, (now + delay, self._seq, reply))
        else:
            self._send(self._bus, reply)

    def _send(self, bus: can.BusABC | None, msg: can.Message) -> None:
        if bus is None:
            return
        try:
            bus.send(msg)
            self.tx_frames += 1
        except can.CanError as exc:
            self.errors.append(f"send failed: {exc}")
