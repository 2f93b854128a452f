"""Reference simulator of one motor + wheel on a bench under a torque command.

The rotor is integrated at a fine internal step (``substeps`` per sample) with
the set-valued friction stepping of :mod:`tribology._stepping`, so stick-slip is
resolved physically. Sampling mimics a RobStride 05 polled over CAN: 500 Hz,
16-bit quantisation of position over +-4*pi rad, velocity over +-50 rad/s and
torque over +-5.5 N m, temperature in 0.1 degC steps, with configurable noise.

It is used to generate test data, by the CAN motor emulator (stepwise API:
:meth:`BenchSimulator.advance` / :meth:`BenchSimulator.measure`) and as the
reference that the MuJoCo bench rig must reproduce.

The rig (:class:`~tribology.rig.BenchRig`) is a free wheel by default; a pendulum adds its
inertia to the model's ``J`` and its gravity torque -m*g*l*sin(q) to the axis (evaluated at
the midpoint angle of each fine step; not transmitted by the drive, so a load-dependent
friction sees only the motor's torque). ``extra_damping`` [N m s/rad] is added to ``Dv``
while it is set: a servo's back-EMF while current flows (:mod:`tribology.servo_bench`);
``drive_gate`` 0 cuts the applied drive torque (a servo's open bridge) whatever the delayed
command holds.
"""

from __future__ import annotations

import bisect
import math
from collections.abc import Mapping
from dataclasses import dataclass, field

import numpy as np

from tribology._backend import MATH
from tribology._model import RotorModel
from tribology.rig import BenchRig


def quantize(x: np.ndarray | float, limit: float, bits: int = 16) -> np.ndarray:
    """Clip to [-limit, limit] and round to the u16 grid x = u*(2*limit)/(2**bits - 1) - limit."""
    levels = (1 << bits) - 1
    step = 2.0 * limit / levels
    u = np.clip(np.round((np.asarray(x, dtype=float) + limit) / step), 0, levels)
    return u * step - limit


@dataclass(frozen=True)
class SensorSpec:
    """How the motor reports its state (RobStride 05 defaults).

    Noise standard deviations are in SI units; ranges are the symmetric
    full-scale values of the 16-bit fields. Position is reported unwrapped
    (cumulative), quantised with the +-4*pi grid step.
    """

    rate_hz: float = 500.0
    q_range: float = 4.0 * math.pi
    qd_range: float = 50.0
    tau_range: float = 5.5
    bits: int = 16
    qd_noise: float = 0.02
    q_noise: float = 0.0
    tau_noise: float = 0.005
    temp_noise: float = 0.0

    @property
    def q_step(self) -> float:
        return 2.0 * self.q_range / ((1 << self.bits) - 1)

    def measure_q(self, q: np.ndarray, rng: np.random.Generator) -> np.ndarray:
        q = np.asarray(q, dtype=float) + (rng.normal(0.0, self.q_noise, np.shape(q)) if self.q_noise else 0.0)
        return np.round(q / self.q_step) * self.q_step

    def measure_qd(self, qd: np.ndarray, rng: np.random.Generator) -> np.ndarray:
        qd = np.asarray(qd, dtype=float) + (rng.normal(0.0, self.qd_noise, np.shape(qd)) if self.qd_noise else 0.0)
        return quantize(qd, self.qd_range, self.bits)

    def measure_tau(self, tau: np.ndarray, rng: np.random.Generator) -> np.ndarray:
        tau = np.asarray(tau, dtype=float) + (rng.normal(0.0, self.tau_noise, np.shape(tau)) if self.tau_noise else 0.0)
        return quantize(tau, self.tau_range, self.bits)

    def measure_temp(self, temp: np.ndarray, rng: np.random.Generator) -> np.ndarray:
        temp = np.asarray(temp, dtype=float) + (
            rng.normal(0.0, self.temp_noise, np.shape(temp)) if self.temp_noise else 0.0
        )
        return np.round(temp * 10.0) / 10.0


@dataclass(frozen=True)
class ThermalSpec:
    """First-order winding temperature: C*dT/dt = k_cu*tau^2 - (T - T_amb)/R_th.

    ``k_cu`` [W/(N m)^2] is the copper loss per squared torque, ``r_th`` [K/W]
    the winding-to-ambient resistance and ``tau_th`` [s] the time constant.
    """

    ambient_c: float = 25.0
    k_cu: float = 5.0
    r_th: float = 2.0
    tau_th: float = 300.0


@dataclass
class BenchTrace:
    """Arrays of one simulated bench run; ``*_true`` are noise-free."""

    t: np.ndarray
    tau_cmd: np.ndarray
    tau_applied: np.ndarray
    q_true: np.ndarray
    qd_true: np.ndarray
    q: np.ndarray
    qd: np.ndarray
    tau_meas: np.ndarray
    temp_c: np.ndarray


@dataclass
class BenchSimulator:
    """Motor + wheel on a bench; stepwise (:meth:`advance`) or batch (:meth:`simulate`)."""

    model: RotorModel
    params: Mapping[str, float]
    sensor: SensorSpec = field(default_factory=SensorSpec)
    thermal: ThermalSpec = field(default_factory=ThermalSpec)
    substeps: int = 10
    q0: float = 0.0
    rig: BenchRig = field(default_factory=BenchRig)
    extra_damping: float = 0.0  # N m s/rad added to Dv (a servo's back-EMF while current flows)
    drive_gate: float = 1.0  # 1 while the driver can pass current, 0 with its bridge open (no torque at all)

    def __post_init__(self) -> None:
        self.params = self.model.check(self.params)
        if self.substeps < 1:
            raise ValueError("substeps must be >= 1")
        self.reset()

    # -- stepwise API ------------------------------------------------------------------
    def reset(self, q0: float | None = None, qd0: float = 0.0) -> None:
        self.t = 0.0
        self.q = float(self.q0 if q0 is None else q0)
        self.qd = float(qd0)
        self.temp_c = self.thermal.ambient_c
        self.tau_applied = 0.0
        self.extra = self.model.initial_extra()
        self._cmd_t: list[float] = [-math.inf]
        self._cmd_v: list[float] = [0.0]

    def command(self, tau_cmd: float) -> None:
        """Register a new torque command at the current time (held until the next)."""
        self._cmd_t.append(self.t)
        self._cmd_v.append(float(tau_cmd))
        if len(self._cmd_t) > 4096:  # keep the history bounded (delays are << 4096 samples)
            del self._cmd_t[:2048], self._cmd_v[:2048]

    def _command_at(self, t: float) -> float:
        i = bisect.bisect_right(self._cmd_t, t) - 1
        return self._cmd_v[max(i, 0)]

    def advance(self, duration: float) -> None:
        """Integrate ``duration`` seconds at the fine internal step."""
        p, model, xp = self.params, self.model, MATH
        n = max(1, int(round(duration * self.sensor.rate_hz * self.substeps)))
        h = duration / n
        delay = float(model.command_delay(p))
        if delay < 0:
            raise ValueError(
                f"negative command delay {delay:g} s: states leading their commands is a logging offset, not "
                "physics; shift the samples instead of simulating it"
            )
        th = self.thermal
        tau = self.tau_applied
        dyn = self._dynamics_params()
        pendulum = self.rig.kind == "pendulum"
        for _ in range(n):
            t_mid = self.t + 0.5 * h
            tau = float(model.applied_torque(p, self.drive_gate * self._command_at(t_mid - delay), xp))
            ext = self.rig.torque(self.q + 0.5 * h * self.qd) if pendulum else None
            v_new, self.extra = model.step_state(
                dyn, self.qd, self.extra, self.q, tau, h, self.t, self.temp_c, xp, external=ext
            )
            self.q += 0.5 * h * (self.qd + v_new)
            self.qd = v_new
            self.t += h
        self.tau_applied = tau
        dT = (th.k_cu * tau * tau - (self.temp_c - th.ambient_c) / th.r_th) * th.r_th / th.tau_th
        self.temp_c += duration * dT

    def _dynamics_params(self) -> Mapping[str, float]:
        """The model's parameters with the rig's inertia added to J and ``extra_damping`` to Dv."""
        if not self.rig.inertia and not self.extra_damping:
            return self.params
        return {
            **self.params,
            "J": self.params["J"] + self.rig.inertia,
            "Dv": self.params["Dv"] + self.extra_damping,
        }

    def measure(self, rng: np.random.Generator) -> tuple[float, float, float, float]:
        """One sensor reading (q [rad], qd [rad/s], tau [N m], temperature [degC])."""
        s = self.sensor
        return (
            float(s.measure_q(self.q, rng)),
            float(s.measure_qd(self.qd, rng)),
            float(s.measure_tau(self.tau_applied, rng)),
            float(s.measure_temp(self.temp_c, rng)),
        )

    # -- batch API ---------------------------------------------------------------------
    def simulate(self, tau_cmd: np.ndarray, rng: np.random.Generator | int | None = 0) -> BenchTrace:
        """Run a whole command sequence sampled at ``sensor.rate_hz``.

        Sample k reports the state at t_k = k/rate; ``tau_cmd[k]`` is sent right
        after that reading and held until t_{k+1} (as a polled CAN loop does).
        """
        rng = np.random.default_rng(rng) if not isinstance(rng, np.random.Generator) else rng
        tau_cmd = np.asarray(tau_cmd, dtype=float)
        n = tau_cmd.size
        dt = 1.0 / self.sensor.rate_hz
        self.reset()
        out = np.empty((6, n))
        for k in range(n):
            out[:, k] = (self.t, self.q, self.qd, self.tau_applied, self.temp_c, 0.0)
            self.command(tau_cmd[k])
            self.advance(dt)
        t, q_true, qd_true, tau_app, temp = out[:5]
        s = self.sensor
        return BenchTrace(
            t=np.arange(n) * dt,
            tau_cmd=tau_cmd.copy(),
            tau_applied=tau_app.copy(),
            q_true=q_true.copy(),
            qd_true=qd_true.copy(),
            q=s.measure_q(q_true, rng),
            qd=s.measure_qd(qd_true, rng),
            tau_meas=s.measure_tau(tau_app, rng),
            temp_c=s.measure_temp(temp, rng),
        )
