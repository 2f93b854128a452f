"""A position-controlled servo on the bench: firmware P(D) loop, DC motor, friction and the rig.

The host writes a goal position and the torque-enable flag at its own (jittered) rate and
reads the state back, as Rhoban's BAM recorder does. The firmware runs at ``firmware_hz``:
each tick it reads its encoder (quantised to the family's counts per turn), computes the duty
(:class:`~tribology.servo.ServoInput`) and holds the voltage until the next tick. The torque
source kt/R*V goes through the friction model's command path (a ``latency`` effect delays it, a
``deadzone`` acts on it in N m); the back-EMF kt^2/R is added to the damping while current
flows (torque enabled, or a braking driver), and an open bridge passes no torque at once, whatever
voltage the delayed command path still holds; the pendulum's gravity acts throughout, so a
torque-off phase is a free fall of the arm, simulated like the rest.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field

import numpy as np

from tribology._model import RotorModel
from tribology.rig import BenchRig
from tribology.servo import ServoInput
from tribology.simulator import BenchSimulator, SensorSpec, ThermalSpec

RPM = 2.0 * math.pi / 60.0
Goal = Callable[[float], tuple[float, bool]]  # t [s] -> (goal position [rad], torque enabled)


@dataclass(frozen=True)
class ServoSensor:
    """What the servo reports to the host (position quantised to the family's counts; the rest below)."""

    speed_step: float = 0.11 * RPM  # rad/s per unit of the speed register (Dynamixel MX: 0.11 rpm)
    speed_noise: float = 0.0  # rad/s, before quantisation
    volts_step: float = 0.1  # V per unit of the input-voltage register
    volts_noise: float = 0.05  # V, supply ripple seen by the voltage register


@dataclass
class ServoTrace:
    """One run sampled at the host's read times; ``*_true`` noise-free, ``volts`` what the firmware applied."""

    t: np.ndarray
    goal: np.ndarray
    enable: np.ndarray
    q_true: np.ndarray
    qd_true: np.ndarray
    q: np.ndarray
    qd: np.ndarray
    duty: np.ndarray
    volts: np.ndarray
    supply: np.ndarray
    temp_c: np.ndarray


@dataclass
class ServoBench:
    """Servo + rig emulator: ``params`` the friction model's values (J motor-side), ``motor`` kt [N m/A], R [ohm]."""

    model: RotorModel
    params: Mapping[str, float]
    motor: Mapping[str, float]
    servo: ServoInput
    rig: BenchRig = field(default_factory=BenchRig)
    supply_voltage: float = 12.0  # V
    firmware_hz: float = 1000.0  # the firmware's control rate (an emulator setting)
    substeps: int = 4  # fine integration steps per firmware tick
    sensor: ServoSensor = field(default_factory=ServoSensor)
    thermal: ThermalSpec = field(default_factory=ThermalSpec)

    def __post_init__(self) -> None:
        for key in ("kt", "R"):
            if not self.motor.get(key, 0.0) > 0.0:
                raise ValueError(f"servo motor needs a positive {key}")
        if not self.supply_voltage > 0.0 or not self.firmware_hz > 0.0:
            raise ValueError("supply_voltage [V] and firmware_hz [Hz] must be positive")

    def run(
        self,
        goal: Goal,
        duration: float,
        host_dt: float = 0.005,
        host_jitter: float = 0.0,
        rng: np.random.Generator | int | None = 0,
        q0: float | None = None,
    ) -> ServoTrace:
        """Drive the servo with ``goal(t)`` for ``duration`` [s]; the host reads every ``host_dt`` [s].

        ``host_jitter`` [s] is the std of the host period (a software loop); host times fall on the
        firmware's tick grid. ``q0`` [rad] defaults to the first goal.
        """
        rng = rng if isinstance(rng, np.random.Generator) else np.random.default_rng(rng)
        fw_dt = 1.0 / self.firmware_hz
        n_fw = int(round(duration / fw_dt))
        kt, R = float(self.motor["kt"]), float(self.motor["R"])
        sim = BenchSimulator(
            self.model,
            dict(self.params),
            sensor=SensorSpec(rate_hz=self.firmware_hz),
            thermal=self.thermal,
            substeps=self.substeps,
            rig=self.rig,
        )
        sim.reset(q0=goal(0.0)[0] if q0 is None else q0)
        ticks = self._host_ticks(n_fw, host_dt * self.firmware_hz, host_jitter * self.firmware_hz, rng)
        step_q = 2.0 * math.pi / self.servo.spec.counts_per_rev
        rows = []
        goal_now, enabled = goal(0.0)
        next_host = 0
        for j in range(n_fw):
            t = j * fw_dt
            read = next_host < ticks.size and ticks[next_host] == j
            if read:  # the host writes the goal and flag, then reads the state back
                goal_now, enabled = goal(t)
                next_host += 1
            q_enc = round(sim.q / step_q) * step_q
            volts = float(self.servo.voltage(goal_now, q_enc, sim.qd, self.supply_voltage, bool(enabled)))
            if read:
                rows.append((t, goal_now, float(bool(enabled)), sim.q, sim.qd, volts, sim.temp_c))
            sim.command(kt / R * volts)
            flows = float(self.servo.connected(bool(enabled)))
            sim.extra_damping, sim.drive_gate = kt * kt / R * flows, flows
            sim.advance(fw_dt)
        t, g, en, q, qd, volts, temp = (np.array(c) for c in zip(*rows))
        s = self.sensor
        supply = np.round((self.supply_voltage + rng.normal(0.0, s.volts_noise, t.size)) / s.volts_step) * s.volts_step
        speed = qd + (rng.normal(0.0, s.speed_noise, t.size) if s.speed_noise else 0.0)
        return ServoTrace(
            t=t,
            goal=g,
            enable=en,
            q_true=q,
            qd_true=qd,
            q=np.round(q / step_q) * step_q,
            qd=np.round(speed / s.speed_step) * s.speed_step,
            duty=volts / self.supply_voltage,
            volts=volts,
            supply=supply,
            temp_c=np.round(temp),
        )

    @staticmethod
    def _host_ticks(n_fw: int, period: float, jitter: float, rng: np.random.Generator) -> np.ndarray:
        """Firmware tick indices of the host's reads: a period of ``period`` ticks with ``jitter`` ticks std."""
        count = 2 * int(n_fw / max(period, 1.0)) + 2  # more than enough reads; those past the end are dropped
        steps = np.maximum(1, np.round(period + rng.normal(0.0, jitter, count)))
        ticks = np.concatenate([[0], np.cumsum(steps)]).astype(int)
        return ticks[ticks < n_fw]
