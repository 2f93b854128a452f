"""The in-memory recording: one motor's samples, whatever file it came from.

CSV and MCAP loaders both produce :class:`Recording` objects, and everything
downstream (fit, diagnosis, bench replay) reads only this structure.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from sysid.errors import RecordingError

REQUIRED_COLUMNS = ("t", "tau_cmd", "q", "qd")
OPTIONAL_COLUMNS = ("tau_meas", "temp_c")
RAD_PER_DEG = math.pi / 180.0

# Full-scale values of the RobStride feedback fields, per motor model.
MOTOR_LIMITS: dict[str, dict[str, float]] = {
    "rs05": {"qd_range": 50.0, "tau_range": 5.5},
    "rs01": {"qd_range": 44.0, "tau_range": 17.0},
}
DEFAULT_MOTOR_MODEL = "rs05"


@dataclass
class Recording:
    """Samples of one motor under a torque command (SI units, radians).

    Attributes:
      t: sample time [s], strictly increasing; for logged data the device clock when
        it is usable (see :meth:`prefer_device_time`), else host receive time.
      tau_cmd: commanded torque [N m], held from t[k] until t[k+1].
      q: unwrapped wheel angle [rad]; qd: wheel velocity [rad/s].
      tau_meas: torque the motor reports [N m] (optional); temp_c: winding
        temperature [degC] (optional).
      t_device: device-side timestamps [s] when the source had them; t_host: host
        receive times [s] (kept when ``t`` was switched to the device clock).
      motor: motor identifier (CAN id as text for logged data).
      meta: free-form metadata (motor model, experiment, synthetic truth...).
      source: file the samples came from; sha256: hash of that file.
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

    def __post_init__(self) -> None:
        for name in ("t", "tau_cmd", "q", "qd", "tau_meas", "temp_c", "t_device", "t_host"):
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
        return str(self.meta.get("motor_model", DEFAULT_MOTOR_MODEL)).lower()

    @property
    def limits(self) -> dict[str, float]:
        limits = dict(MOTOR_LIMITS.get(self.motor_model, MOTOR_LIMITS[DEFAULT_MOTOR_MODEL]))
        for key in ("qd_range", "tau_range"):
            if key in self.meta:
                limits[key] = float(self.meta[key])
        return limits

    @property
    def label(self) -> str:
        return f"{self.source} (motor {self.motor})"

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
    def validate(self, min_samples: int = 50) -> list[str]:
        """Raise :class:`RecordingError` on bad data; return a list of warnings.

        Checks: equal lengths, finite values, strictly increasing time, a plausible
        sample period (seconds, not ms), enough samples, torques within the motor's
        range, and that q/qd are radians (q is compared with the integral of qd).
        Saturated velocity or torque readings are reported as warnings.
        """
        where = self.label
        columns = {name: getattr(self, name) for name in ("t", "tau_cmd", "q", "qd", "tau_meas", "temp_c")}
        lengths = {name: a.size for name, a in columns.items() if a is not None}
        if len(set(lengths.values())) != 1:
            raise RecordingError(f"{where}: columns have different lengths {lengths}")
        if self.n == 0:
            raise RecordingError(f"{where}: no samples")
        for name, a in columns.items():
            if a is None:
                continue
            bad = np.flatnonzero(~np.isfinite(a))
            if bad.size:
                raise RecordingError(
                    f"{where}: column {name} has {bad.size} NaN/inf value(s), first at sample {bad[0]}"
                    + (" (truncated file?)" if bad[0] == self.n - 1 else "")
                )
        if self.n < min_samples:
            raise RecordingError(f"{where}: only {self.n} samples; a fit needs at least {min_samples}")
        dt = np.diff(self.t)
        back = np.flatnonzero(dt < 0)
        if back.size:
            i = back[0] + 1
            raise RecordingError(
                f"{where}: time goes backwards at sample {i} (t={self.t[i]:.6g} s after {self.t[i - 1]:.6g} s)"
            )
        dup = np.flatnonzero(dt == 0)
        if dup.size:
            i = dup[0] + 1
            raise RecordingError(f"{where}: duplicate time at sample {i} (t={self.t[i]:.6g} s)")
        period = float(np.median(dt))
        if period > 0.1:
            raise RecordingError(
                f"{where}: median sample period is {period:g}; expected seconds at 10 Hz..10 kHz (is t in ms?)"
            )
        if period < 1e-4:
            raise RecordingError(
                f"{where}: median sample period is {period:g} s; expected 10 Hz..10 kHz (is t in a wrong unit?)"
            )
        limits = self.limits
        tau_max = float(np.max(np.abs(self.tau_cmd)))
        if tau_max > 1.5 * limits["tau_range"]:
            raise RecordingError(
                f"{where}: |tau_cmd| reaches {tau_max:g}, beyond the {self.motor_model} limit "
                f"{limits['tau_range']:g} N m (is torque in mN m?)"
            )
        self._check_radians(where)
        warnings: list[str] = []
        sat_qd = int(np.count_nonzero(np.abs(self.qd) >= 0.995 * limits["qd_range"]))
        if sat_qd:
            warnings.append(
                f"{where}: {sat_qd} velocity sample(s) at the {limits['qd_range']:g} rad/s full scale "
                "(saturated); they are left out of the fit"
            )
        for name in ("tau_cmd", "tau_meas"):
            a = columns[name]
            if a is not None:
                sat = int(np.count_nonzero(np.abs(a) >= 0.995 * limits["tau_range"]))
                if sat:
                    warnings.append(
                        f"{where}: {sat} {name} sample(s) at the {limits['tau_range']:g} N m limit (saturated)"
                    )
        return warnings

    def _check_radians(self, where: str) -> None:
        """Compare the travelled angle with the integral of qd: a ratio of 57.3 means degrees."""
        travelled = float(np.sum(np.abs(np.diff(self.q))))
        integral = float(np.sum(0.5 * np.abs(self.qd[1:] + self.qd[:-1]) * np.diff(self.t)))
        if integral < 0.5 and travelled < 0.5 / RAD_PER_DEG:
            return  # too little motion to tell
        ratio = travelled / max(integral, 1e-12)
        if 40.0 < ratio < 80.0:
            raise RecordingError(
                f"{where}: q changes {ratio:.0f}x faster than the integral of qd; q looks like degrees, convert to rad"
            )
        if 1 / 80.0 < ratio < 1 / 40.0:
            raise RecordingError(
                f"{where}: q changes {1 / ratio:.0f}x slower than the integral of qd; "
                "qd looks like deg/s, convert to rad/s"
            )
