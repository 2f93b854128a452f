"""Batched closed-loop simulation of servo recordings: the firmware loop, DC motor, friction and rig.

For each recording the goal position, torque-enable flag and supply voltage [V] are replayed
on the firmware's tick grid (``firmware_hz`` from the metadata, else 1000 Hz) as the host wrote
them (zero-order hold from each sample's timestamp), and the firmware loop is closed on the
*simulated* angle and velocity, as on :class:`tribology.servo_bench.ServoBench`:

    V       = clip(kp_s*(goal - q) - kd_s*qd, -max_duty, max_duty) * supply   (torque enabled, else 0)
    (J + J_rig)*qdd = kt/R*V - (Dv + c*kt^2/R)*qd - F_dry*Sign(qd) - m_eff*g*l*sin(q)

with ``c = 1`` while current flows (torque enabled, or a braking driver) and 0 when the bridge
is open. Each tick the voltage is held; the rotor is integrated with the model's own step (set-valued
friction, or LuGre's bristle update: :meth:`tribology.RotorModel.step_state`, the gravity at the step's
midpoint angle, the angle by the trapezoidal rule), the bench simulator's stepping. The simulated angle is read at
the sample times by linear interpolation between ticks. A ``latency`` effect delays the torque
source kt/R*V (each tick gets the tick mean of the delayed hold, :class:`_DelayLine`) while the
bridge passes current (an open bridge cuts the torque at once), as on the bench emulator.

Columns of the batch are (parameter set, recording) pairs, so a finite-difference Jacobian over
every parameter and recording is one vectorised run.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass

import numpy as np

from sysid.recording.base import Recording
from sysid.recording.servo import rig_from_meta, servo_input
from tribology import NUMPY, RotorModel
from tribology.errors import FitError
from tribology.servo import current_flows, firmware_voltage

DEFAULT_FIRMWARE_HZ = 1000.0  # Hz, when the recording does not state its firmware rate


@dataclass
class ServoRun:
    """One recording on its firmware tick grid (angles [rad], volts [V], times [s])."""

    label: str
    t: np.ndarray  # sample times, from 0 [s]
    q: np.ndarray  # measured angle at the samples [rad]
    h: float  # firmware tick [s]
    goal: np.ndarray  # per tick [rad]
    enable: np.ndarray  # per tick, 0/1
    supply: np.ndarray  # per tick [V]
    q0: float
    qd0: float
    kp_duty: float  # duty per rad
    kd_duty: float  # duty s/rad
    max_duty: float
    brakes: bool
    rig_inertia: float  # kg m^2
    gravity_moment: float  # N m (0 for a wheel)
    temp: np.ndarray  # winding temperature per tick [degC] (25 when the log has none)
    kp: float
    trajectory: str

    @property
    def n_ticks(self) -> int:
        return self.goal.size


def servo_run(rec: Recording) -> ServoRun:
    """The recording's inputs on the firmware tick grid; one-line FitError for what cannot be replayed."""
    where = rec.label
    servo = servo_input(rec.meta, where)
    rig = rig_from_meta(rec.meta, where)
    hz = rec.meta.get("firmware_hz", DEFAULT_FIRMWARE_HZ)
    if isinstance(hz, bool) or not isinstance(hz, (int, float)) or not 50.0 <= hz <= 100_000.0:
        raise FitError(f"{where}: metadata firmware_hz is {hz!r}; expected the servo's control rate in Hz (50-100000)")
    if rec.goal_position is None or rec.torque_enable is None:
        raise FitError(f"{where}: a servo fit needs goal_position and torque_enable samples")
    h = 1.0 / float(hz)
    t = rec.t - rec.t[0]
    n_ticks = int(math.floor(t[-1] / h + 1e-6)) + 1
    ticks = np.arange(n_ticks) * h
    k = np.clip(np.searchsorted(t, ticks + 1e-6 * h, side="right") - 1, 0, rec.n - 1)
    supply = rec.supply_v if rec.supply_v is not None else np.full(rec.n, float(rec.meta["supply_voltage"]))
    temp = np.asarray(rec.temp_c, float)[k] if rec.temp_c is not None else np.full(n_ticks, 25.0)
    return ServoRun(
        label=where,
        t=t,
        q=np.asarray(rec.q, float),
        h=h,
        goal=np.asarray(rec.goal_position, float)[k],
        enable=(np.asarray(rec.torque_enable) > 0.5).astype(float)[k],
        supply=np.asarray(supply, float)[k],
        q0=float(rec.q[0]),
        qd0=float(rec.qd[0]),
        kp_duty=servo.kp_duty,
        kd_duty=servo.kd_duty,
        max_duty=servo.max_duty,
        brakes=servo.brakes,
        rig_inertia=rig.inertia,
        gravity_moment=rig.gravity_moment if rig.kind == "pendulum" else 0.0,
        temp=temp,
        kp=servo.kp,
        trajectory=str(rec.meta.get("trajectory", "")),
    )


def _stack(runs: Sequence[ServoRun], attr: str, n: int) -> np.ndarray:
    """(n, len(runs)) per-tick input, each run padded with its last value."""
    out = np.empty((n, len(runs)))
    for c, run in enumerate(runs):
        a = getattr(run, attr)
        out[: a.size, c] = a
        out[a.size :, c] = a[-1]
    return out


class _DelayLine:
    """The torque source kt/R*V [N m] delayed by the model's command delay, per column, on the tick grid.

    Over tick j the firmware's held source, delayed by d = (m + f) ticks, is tick j-m for a
    fraction 1-f of the tick and tick j-m-1 for f: the tick's mean is their weighted sum (what a
    zero-order hold delayed by d applies on average over the tick; zero before the first tick).
    The weights vary continuously with d, so a finite-difference step in the delay sees the change.
    """

    def __init__(self, model: RotorModel, p: Mapping[str, np.ndarray], h: np.ndarray):
        lag = np.asarray(model.command_delay(p), float) / h
        self.m = np.floor(lag).astype(int)
        self.f = lag - self.m
        self.cols = np.arange(h.size)
        self.size = int(math.ceil(model.max_delay / float(np.min(h)))) + 2  # a ring of the last ticks
        self.hist = np.zeros((self.size, h.size))

    def push(self, j: int, source: np.ndarray) -> np.ndarray:
        """Store tick j's source and return the delayed source acting over tick j [N m]."""
        self.hist[j % self.size] = source
        newer, older = j - self.m, j - self.m - 1
        at = lambda k: np.where(k >= 0, self.hist[k % self.size, self.cols], 0.0)  # noqa: E731
        return (1.0 - self.f) * at(newer) + self.f * at(older)


def simulate_batch(
    model: RotorModel,
    runs: Sequence[ServoRun],
    values: Sequence[Mapping[str, float]],
    substeps: int = 1,
) -> list[list[np.ndarray]]:
    """Simulated angle [rad] at every sample: ``out[i][r]`` for parameter set ``values[i]`` and ``runs[r]``.

    ``model`` is the friction model (J [kg m^2] motor side, Dc [N m], Dv [N m s/rad], effects);
    each parameter set also holds kt [N m/A] and R [ohm].
    """
    if model.min_delay < 0.0:
        raise FitError("a servo fit cannot lead its commands (negative delay); a latency is a delay >= 0")
    cols = [run for _ in values for run in runs]
    n_sets, n_runs = len(values), len(runs)
    p = {name: np.repeat([float(v[name]) for v in values], n_runs) for name in values[0]}
    n = max(run.n_ticks for run in runs)
    h = np.array([run.h for run in cols])
    goal, enable, supply, temp = (_stack(cols, a, n) for a in ("goal", "enable", "supply", "temp"))
    kp = np.array([run.kp_duty for run in cols])
    kd = np.array([run.kd_duty for run in cols])
    md = np.array([run.max_duty for run in cols])
    brakes = np.array([run.brakes for run in cols], bool)
    moment = np.array([run.gravity_moment for run in cols])
    gain = p["kt"] / p["R"]
    emf = p["kt"] * gain
    J = p["J"] + np.array([run.rig_inertia for run in cols])
    q = np.array([run.q0 for run in cols])
    qd = np.array([run.qd0 for run in cols])
    hs = h / substeps
    extra = None  # internal friction states (LuGre's bristles), set at the first tick
    delayed = _DelayLine(model, p, h) if model.max_delay > 0.0 else None
    Q = np.empty((n + 1, q.size))
    for j in range(n):
        Q[j] = q
        en = enable[j] > 0.5
        volts = firmware_voltage(goal[j], q, qd, supply[j], en, kp, kd, md, NUMPY)
        flows = current_flows(en, brakes, NUMPY)
        source = gain * volts if delayed is None else flows * delayed.push(j, gain * volts)
        tau = model.applied_torque(p, source, NUMPY)
        dyn = {**p, "J": J, "Dv": p["Dv"] + emf * flows}
        if extra is None:  # bristles at rest holding the first tick's drive, or sliding with the initial speed
            extra = model.reset_extra(dyn, qd, model.drive_torque(dyn, tau, q, NUMPY) - moment * np.sin(q), NUMPY)
        for _ in range(substeps):
            ext = -moment * np.sin(q + 0.5 * hs * qd)
            v_new, extra = model.step_state(dyn, qd, extra, q, tau, hs, j * h, temp[j], NUMPY, external=ext)
            q = q + 0.5 * hs * (qd + v_new)
            qd = v_new
    Q[n] = q
    out: list[list[np.ndarray]] = []
    for i in range(n_sets):
        row = []
        for r, run in enumerate(runs):
            x = run.t / run.h
            k = np.minimum(np.floor(x).astype(int), n - 1)
            f = x - k
            col = Q[:, i * n_runs + r]
            row.append((1.0 - f) * col[k] + f * col[k + 1])
        out.append(row)
    return out
