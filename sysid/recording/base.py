"""The in-memory recording: one motor's samples, whatever file it came from.

CSV and MCAP loaders both produce :class:`Recording` objects, and everything
downstream (fit, diagnosis, bench replay) reads only this structure.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np

from sysid.recording.sanity import (
    DC_MOTOR_MODEL,
    DEFAULT_MOTOR_MODEL,
    MIN_SAMPLES,
    MOTOR_LIMITS,
    check_samples,
    motor_limits,
    recording_warnings,
)
from sysid.recording.voltage import is_voltage_input

REQUIRED_COLUMNS = ("t", "tau_cmd", "q", "qd")
SERVO_COLUMNS = ("goal_position", "torque_enable", "supply_v")
SAMPLE_EXTRAS = ("duty", *SERVO_COLUMNS)  # optional per-sample arrays besides tau_meas/temp_c
OPTIONAL_COLUMNS = ("tau_meas", "temp_c")
# the units sanity layer owns the motor models' limits; re-exported here for the readers
__all__ = ["DEFAULT_MOTOR_MODEL", "MOTOR_LIMITS", "OPTIONAL_COLUMNS", "REQUIRED_COLUMNS", "Recording"]


@dataclass
class Recording:
    """Samples of one motor under a torque command (SI units, radians).

    Attributes:
      t: sample time [s], strictly increasing; for logged data the device clock when
        it is usable (see :meth:`prefer_device_time`), else host receive time.
      tau_cmd: the command, held from t[k] until t[k+1]: torque [N m], or for metadata ``input: duty`` /
        ``input: voltage`` the terminal voltage [V] (duty * supply_voltage; see :mod:`sysid.recording.voltage`).
      q: unwrapped wheel angle [rad]; qd: wheel velocity [rad/s].
      tau_meas: torque the motor reports [N m] (optional); temp_c: winding
        temperature [degC] (optional).
      t_device: device-side timestamps [s] when the source had them; t_host: host
        receive times [s] (kept when ``t`` was switched to the device clock).
      motor: motor identifier (CAN id as text for logged data).
      meta: free-form metadata (motor model, experiment, synthetic truth...).
      source: file the samples came from; sha256: hash of that file.
      file_lines: the file line of each sample (CSV), so messages can name both.
      duty: the PWM duty [-1, 1] as recorded (``input: duty``), else None.
      goal_position [rad], torque_enable (1.0/0.0), supply_v [V]: a position-controlled servo's
        goal, torque-enable flag and measured supply per sample (``input: servo``,
        :mod:`sysid.recording.servo`); ``tau_cmd`` then holds the voltage its firmware applied.
    """

    t: np.ndarray
    tau_cmd: np.ndarray
    q: np.ndarray
    qd: np.ndarray
    tau_meas: np.ndarray | None = None
    temp_c: np.ndarray | None = None
    t_device: np.ndarray | None = None
    t_host: np.ndarray | None = None
    motor: str = "1"
    meta: dict[str, Any] = field(default_factory=dict)
    source: str = "<memory>"
    sha256: str = ""
    file_lines: np.ndarray | None = None  # file line (1-based) of each sample, where the reader knows it
    sample_offset: int = 0  # index of sample 0 in the file's recording (a piece or a slice of it)
    pieces: dict[str, Any] | None = None  # how the loader split the file's recording at time holes
    duty: np.ndarray | None = None  # recorded PWM duty (input: duty); tau_cmd then holds duty*supply_voltage [V]
    goal_position: np.ndarray | None = None  # servo goal [rad] (input: servo)
    torque_enable: np.ndarray | None = None  # servo torque enabled, 1.0 or 0.0 (input: servo)
    supply_v: np.ndarray | None = None  # servo supply voltage per sample [V] (input: servo)

    def __post_init__(self) -> None:
        for name in ("t", "tau_cmd", "q", "qd", "tau_meas", "temp_c", "t_device", "t_host", *SAMPLE_EXTRAS):
            value = getattr(self, name)
            if value is not None:
                setattr(self, name, np.asarray(value, dtype=float))

    # -- basic properties ---------------------------------------------------------------
    @property
    def n(self) -> int:
        return int(self.t.size)

    @property
    def duration(self) -> float:
        return float(self.t[-1] - self.t[0]) if self.n > 1 else 0.0

    @property
    def dt(self) -> float:
        """Median sample period [s]."""
        return float(np.median(np.diff(self.t))) if self.n > 1 else float("nan")

    @property
    def motor_model(self) -> str:
        default = DC_MOTOR_MODEL if is_voltage_input(self.meta) else DEFAULT_MOTOR_MODEL
        return str(self.meta.get("motor_model", default)).lower()

    @property
    def limits(self) -> dict[str, float]:
        """Full-scale velocity [rad/s] and torque [N m] of the declared motor model (metadata overrides)."""
        return motor_limits(self.meta, self.label)[1]

    def sample_name(self, k: int) -> str:
        """``sample k`` (0-based), with its file line where the reader recorded it."""
        n = k + self.sample_offset
        if self.file_lines is not None and 0 <= k < self.file_lines.size:
            return f"sample {n} (file line {int(self.file_lines[k])})"
        return f"sample {n}"

    @property
    def label(self) -> str:
        piece = f", piece {self.pieces['piece']} of {self.pieces['of']}" if self.pieces else ""
        return f"{self.source} (motor {self.motor}{piece})"

    def slice(self, start: int, stop: int) -> Recording:
        """Samples [start, stop) as a new recording (arrays copied, metadata shared by value)."""

        def cut(a):
            return None if a is None else a[start:stop].copy()

        return Recording(
            t=cut(self.t),
            tau_cmd=cut(self.tau_cmd),
            q=cut(self.q),
            qd=cut(self.qd),
            tau_meas=cut(self.tau_meas),
            temp_c=cut(self.temp_c),
            t_device=cut(self.t_device),
            t_host=cut(self.t_host),
            motor=self.motor,
            meta=dict(self.meta),
            source=self.source,
            sha256=self.sha256,
            file_lines=cut(self.file_lines),
            sample_offset=self.sample_offset + start,
            pieces=self.pieces,
            **{name: cut(getattr(self, name)) for name in SAMPLE_EXTRAS},
        )

    def prefer_device_time(self) -> Recording:
        """Use the device/interface clock as ``t`` when it is strictly increasing and spans
        the same duration as the host clock (within 5 %); keep host times in ``t_host``.

        Host receive times jitter with scheduling (milliseconds under load), while the
        interface stamps when the reply arrived on the bus: integrating the dynamics on
        host time puts the simulated angle out of step with the measured one.
        """
        td = self.t_device
        if td is None or td.size != self.t.size or td.size < 2 or not np.all(np.diff(td) > 0):
            self.meta["time_base"] = "host"
            return self
        span_host, span_dev = self.t[-1] - self.t[0], td[-1] - td[0]
        if span_host <= 0 or abs(span_dev / span_host - 1.0) > 0.05:
            self.meta["time_base"] = "host"
            return self
        self.t_host = self.t
        self.t = td - td[0] + self.t[0]
        self.meta["time_base"] = "device"
        return self

    # -- validation ---------------------------------------------------------------------
    def validate(self, min_samples: int = MIN_SAMPLES) -> list[str]:
        """Raise :class:`RecordingError` on data the declared motor cannot produce; return the warnings.

        The checks are the units sanity layer's (:mod:`sysid.recording.sanity`): lengths, finite
        values, the time base (increasing, seconds, no holes), torque and velocity within the
        motor's full scale, angles that do not jump and are radians, plausible temperatures.
        Saturated samples, time gaps, jitter and a partial recording are warnings.
        """
        optional = {"tau_meas": self.tau_meas, "temp_c": self.temp_c, **{k: getattr(self, k) for k in SAMPLE_EXTRAS}}
        warnings = check_samples(
            self.t, self.tau_cmd, self.q, self.qd, optional, self.meta, self.label, self.sample_name, min_samples
        )
        return recording_warnings(self.meta, self.label, self.pieces) + warnings
