"""The in-memory robot recording: a whole balancing robot, one sample per control step.

:class:`RobotRecording` holds the samples (SI units, radians; orientation quaternions ``w, x, y, z``
of the IMU frame in the world, Euler angles ZYX: R = Rz(yaw) Ry(pitch) Rx(roll)); :func:`timing`
describes a time base; :func:`columns_of` gives the flat columns the files store. Readers and
writers: :mod:`robot_sysid.recording.csv_file`, :mod:`robot_sysid.recording.mcap_file`,
:mod:`robot_sysid.recording.load`; formats: docs/recording-format.md, "Robot recordings".
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from model_gen.rotations import euler_zyx_from_quats
from robot_sysid.recording.columns import ARM_PREFIX, VECTOR_GROUPS, wheel_columns
from tribology.errors import RecordingError

__all__ = ["RobotRecording", "columns_of", "timing", "writable_meta"]

JITTER_WARN = 0.15  # interval std / median above which the time stamps are called jittered
# metadata keys a reader derives (not written back into a file's own metadata)
DERIVED_KEY = "derived"  # file metadata key of the derived fields (field -> how)
_DERIVED_META = (DERIVED_KEY, "column_map", "orientation_source", "run_end", "truncated", "truncated_reason")


@dataclass
class RobotRecording:
    """A balancing robot's samples, one per control step (SI units, radians).

    Attributes:
      t: (n,) step time [s], strictly increasing (jitter allowed).
      tau_cmd: (n, W) wheel torque command [N m], held from t[k] to t[k+1]; W wheels.
      q: (n, W) unwrapped wheel angles [rad]; qd: (n, W) wheel rates [rad/s].
      gyro: (n, 3) IMU angular rate [rad/s], IMU frame.
      quat: (n, 4) w, x, y, z: IMU frame orientation in the world, unit norm (from roll/pitch/yaw,
        ZYX, when only those were recorded).
      acc: (n, 3) IMU specific force [m/s^2]; tau_meas: (n, W) [N m]; xy, vxy: (n, 2) ball centre
        position [m] and velocity [m/s] in the world; cmd_vel: (n, 3) commanded vx, vy [m/s], yaw
        rate [rad/s]; arms: joint name -> (n,) [rad]. All optional.
      meta: metadata; source: the file; sha256: its hash; warnings: what the reader found suspicious;
      derived: field name -> how it was made when the log did not record it (``gyro_x`` -> "derivative of the
        orientation (...)", ``gyro_z`` -> "constant 0 (column map)"); empty for a recording that measured
        every field.
    """

    t: np.ndarray
    tau_cmd: np.ndarray
    q: np.ndarray
    qd: np.ndarray
    gyro: np.ndarray
    quat: np.ndarray
    acc: np.ndarray | None = None
    tau_meas: np.ndarray | None = None
    xy: np.ndarray | None = None
    vxy: np.ndarray | None = None
    cmd_vel: np.ndarray | None = None
    arms: dict[str, np.ndarray] | None = None
    meta: dict = field(default_factory=dict)
    source: str = ""
    sha256: str = ""
    warnings: list[str] = field(default_factory=list)
    derived: dict[str, str] = field(default_factory=dict)

    def __post_init__(self) -> None:
        def array(name: str, value: Any) -> np.ndarray:
            try:
                return np.asarray(value, dtype=float)
            except (TypeError, ValueError):
                raise RecordingError(f"RobotRecording: {name} is not a numeric array") from None

        self.t = array("t", self.t)
        if self.t.ndim != 1:
            raise RecordingError(f"RobotRecording: t has shape {self.t.shape}, expected (n,)")
        n = self.t.size
        self.tau_cmd = array("tau_cmd", self.tau_cmd)
        if self.tau_cmd.ndim != 2 or self.tau_cmd.shape[0] != n or self.tau_cmd.shape[1] < 1:
            raise RecordingError(f"RobotRecording: tau_cmd has shape {self.tau_cmd.shape}, expected (n, W) = ({n}, W)")
        w = self.tau_cmd.shape[1]
        shapes = {"q": w, "qd": w, "gyro": 3, "quat": 4, "acc": 3, "tau_meas": w, "xy": 2, "vxy": 2, "cmd_vel": 3}
        for name, cols in shapes.items():
            value = getattr(self, name)
            if value is None:
                if name in ("q", "qd", "gyro", "quat"):
                    raise RecordingError(f"RobotRecording: {name} is required")
                continue
            a = array(name, value)
            if a.shape != (n, cols):
                raise RecordingError(f"RobotRecording: {name} has shape {a.shape}, expected ({n}, {cols})")
            setattr(self, name, a)
        if self.arms is not None:
            if not isinstance(self.arms, Mapping):
                raise RecordingError("RobotRecording: arms is not a dict of joint name -> (n,) array")
            arms = {}
            for name, value in self.arms.items():
                a = array(f"arms[{name!r}]", value)
                if not isinstance(name, str) or not name:
                    raise RecordingError(f"RobotRecording: arms joint name {name!r} is not a non-empty string")
                if a.shape != (n,):
                    raise RecordingError(f"RobotRecording: arms[{name!r}] has shape {a.shape}, expected ({n},)")
                arms[name] = a
            self.arms = arms
        if not isinstance(self.derived, Mapping) or not all(
            isinstance(k, str) and isinstance(v, str) for k, v in self.derived.items()
        ):
            raise RecordingError("RobotRecording: derived is not a dict of field name -> how it was derived")
        self.derived = dict(self.derived)

    # -- properties ---------------------------------------------------------------------------
    @property
    def n(self) -> int:
        """Number of samples (control steps)."""
        return int(self.t.size)

    @property
    def n_wheels(self) -> int:
        return int(self.tau_cmd.shape[1])

    @property
    def duration(self) -> float:
        """t[-1] - t[0] [s]."""
        return float(self.t[-1] - self.t[0]) if self.n > 1 else 0.0

    @property
    def rate_hz(self) -> float:
        """1 / median step interval [Hz]."""
        return 1.0 / self.timing["median_dt"] if self.n > 1 else float("nan")

    @property
    def timing(self) -> dict[str, Any]:
        """``median_dt`` [s], ``dt_std`` [s], ``jitter`` (std / median), ``jittered`` (jitter > 0.15) and
        ``max_gap`` (the longest interval) [s]."""
        return timing(self.t)

    def rpy(self) -> np.ndarray:
        """(n, 3) ZYX roll, pitch, yaw [rad] from ``quat``."""
        return euler_zyx_from_quats(self.quat)

    def slice(self, i0: int, i1: int) -> RobotRecording:
        """Samples [i0, i1) as a new recording (arrays copied, meta and warnings copied)."""

        def cut(a):
            return None if a is None else a[i0:i1].copy()

        return RobotRecording(
            t=cut(self.t),
            tau_cmd=cut(self.tau_cmd),
            q=cut(self.q),
            qd=cut(self.qd),
            gyro=cut(self.gyro),
            quat=cut(self.quat),
            acc=cut(self.acc),
            tau_meas=cut(self.tau_meas),
            xy=cut(self.xy),
            vxy=cut(self.vxy),
            cmd_vel=cut(self.cmd_vel),
            arms=None if self.arms is None else {k: v[i0:i1].copy() for k, v in self.arms.items()},
            meta=dict(self.meta),
            source=self.source,
            sha256=self.sha256,
            warnings=list(self.warnings),
            derived=dict(self.derived),
        )


def timing(t: np.ndarray) -> dict[str, Any]:
    """The time base of ``t`` [s]: median interval, its std, jitter (std / median), jittered, longest interval."""
    dt = np.diff(np.asarray(t, dtype=float))
    if dt.size == 0:
        nan = float("nan")
        return {"median_dt": nan, "dt_std": nan, "jitter": nan, "jittered": False, "max_gap": nan}
    median = float(np.median(dt))
    std = float(np.std(dt))
    jitter = std / median if median > 0 else float("inf")
    jittered = bool(jitter > JITTER_WARN)
    return {"median_dt": median, "dt_std": std, "jitter": jitter, "jittered": jittered, "max_gap": float(dt.max())}


def columns_of(rec: RobotRecording) -> dict[str, np.ndarray]:
    """The recording as flat columns under the file names (quaternion, not roll/pitch/yaw)."""
    cols: dict[str, np.ndarray] = {"t": rec.t}
    for group in ("tau_cmd", "q", "qd", "tau_meas"):
        a = getattr(rec, group)
        if a is not None:
            cols.update(zip(wheel_columns(group, rec.n_wheels), a.T))
    for group in ("quat", "gyro", "acc", "xy", "vxy", "cmd_vel"):
        a = getattr(rec, group)
        if a is not None:
            cols.update(zip(VECTOR_GROUPS[group], a.T))
    for name, a in (rec.arms or {}).items():
        cols[ARM_PREFIX + name] = a
    return cols


def writable_meta(meta: Mapping[str, Any], derived: Mapping[str, str] | None = None) -> dict[str, Any]:
    """``meta`` without the keys a reader derives (they are not written back into a file), plus ``derived`` (the
    recording's derived fields, read back into :attr:`RobotRecording.derived`) when there are any."""
    out = {k: v for k, v in meta.items() if k not in _DERIVED_META}
    if derived:
        out[DERIVED_KEY] = dict(derived)
    return out
