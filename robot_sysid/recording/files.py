"""Robot recordings: a whole balancing robot, one row (CSV) or message (MCAP) per control step.

:class:`RobotRecording` is the in-memory type; :func:`load_robot_recording` reads a CSV or MCAP file
(optionally through a column mapping file, :mod:`robot_sysid.recording.columns`), checks it and
returns it with its warnings; :func:`write_robot_csv`, :func:`write_robot_mcap` and the streaming
:class:`RobotMcapRecorder` write the two formats. Formats, checks and warnings:
docs/recording-format.md, "Robot recordings". SI units, radians; orientation quaternions are
``w, x, y, z`` of the IMU frame in the world, Euler angles ZYX: R = Rz(yaw) Ry(pitch) Rx(roll).
"""

from __future__ import annotations

import csv
import io
import json
import math
import re
import time
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, BinaryIO

import numpy as np
import pandas as pd

from robot_sysid.recording.columns import (
    ARM_PREFIX,
    VECTOR_GROUPS,
    WHEEL_GROUPS,
    ColumnMap,
    as_column_map,
    wheel_columns,
    wheel_field,
)
from sysid.errors import RecordingError
from sysid.provenance import sha256_file, tool_version
from sysid.recording.csv_file import _parse_meta
from sysid.recording.mcap_file import read_mcap_raw

__all__ = [
    "ROBOT_SCHEMA",
    "ROBOT_TOPIC",
    "RobotMcapRecorder",
    "RobotRecording",
    "is_robot_recording",
    "load_robot_recording",
    "quat_to_rpy",
    "read_robot_csv",
    "read_robot_mcap",
    "rpy_to_quat",
    "write_robot_csv",
    "write_robot_mcap",
]

MIN_ROBOT_SAMPLES = 200
PERIOD_RANGE_S = (0.5e-3, 0.1)  # median control period: 2 kHz .. 10 Hz
JITTER_WARN = 0.15  # interval std / median above which the time stamps are called jittered
GAP_WARN = 5.0  # median periods: a longer interval is reported as a time gap
MIN_QUAT_NORM = 0.5  # below: a zero or unset quaternion, not a rounding error
TILT_DEGREES = 1.6  # rad: |roll| or |pitch| above this in many samples is degrees (or an upside-down IMU)
DEG = math.pi / 180.0
RATIO_DEG = (40.0, 80.0)  # a rate ratio in this band is a degrees/radians mix-up (57.3)
RATIO_BLOCK = 50  # samples per block of the rate comparisons
ACC_IN_G = (0.5, 2.0)  # median |acc| in this band is g, not m/s^2

ROBOT_SCHEMA = "ballbot.RobotStep"
ROBOT_TOPIC = "/robot/step"
ROBOT_METADATA = "ballbot.robot_recording"
ROBOT_END_METADATA = "ballbot.robot_run_end"
ROBOT_FORMAT = "ballbot-robot/1"
END_STATUSES = ("complete", "aborted", "interrupted", "error")
# metadata keys a reader derives (not written back into a file's own metadata)
_DERIVED_META = ("column_map", "orientation_source", "run_end", "truncated", "truncated_reason")


def _vector(description: str, size: int | None = None) -> dict[str, Any]:
    spec: dict[str, Any] = {"type": "array", "items": {"type": ["number", "null"]}, "description": description}
    if size is not None:
        spec["minItems"] = spec["maxItems"] = size
    return spec


ROBOT_STEP_SCHEMA: dict[str, Any] = {
    "title": ROBOT_SCHEMA,
    "description": "One control step of a balancing robot. SI units, radians; null: a non-finite value.",
    "type": "object",
    "properties": {
        "t": {"type": "number", "description": "step time [s]"},
        "tau_cmd": _vector("wheel torque commands [N m], held until the next step"),
        "q": _vector("unwrapped wheel angles [rad]"),
        "qd": _vector("wheel rates [rad/s]"),
        "tau_meas": _vector("measured wheel torques [N m]"),
        "gyro": _vector("IMU angular rate [rad/s], IMU frame", 3),
        "quat": _vector("IMU frame orientation in the world, w x y z", 4),
        "rpy": _vector("IMU frame roll, pitch, yaw [rad], ZYX: R = Rz(yaw) Ry(pitch) Rx(roll)", 3),
        "acc": _vector("IMU specific force [m/s^2], IMU frame", 3),
        "xy": _vector("ball centre position, world [m]", 2),
        "vxy": _vector("ball centre velocity, world [m/s]", 2),
        "cmd_vel": _vector("commanded vx, vy [m/s] and yaw rate [rad/s]", 3),
        "arms": {
            "type": "object",
            "additionalProperties": {"type": ["number", "null"]},
            "description": "arm/head joint angles [rad] by joint name",
        },
    },
    "required": ["t", "tau_cmd", "q", "qd", "gyro"],
}
_DUMPS = json.JSONEncoder(separators=(",", ":"), allow_nan=False).encode


# -- rotations ------------------------------------------------------------------------------
def rpy_to_quat(rpy: np.ndarray) -> np.ndarray:
    """(..., 3) ZYX roll, pitch, yaw [rad] -> (..., 4) unit quaternions w, x, y, z (R = Rz(yaw) Ry(pitch) Rx(roll))."""
    rpy = np.asarray(rpy, dtype=float)
    cr, sr = np.cos(rpy[..., 0] / 2), np.sin(rpy[..., 0] / 2)
    cp, sp = np.cos(rpy[..., 1] / 2), np.sin(rpy[..., 1] / 2)
    cy, sy = np.cos(rpy[..., 2] / 2), np.sin(rpy[..., 2] / 2)
    return np.stack(
        [
            cr * cp * cy + sr * sp * sy,
            sr * cp * cy - cr * sp * sy,
            cr * sp * cy + sr * cp * sy,
            cr * cp * sy - sr * sp * cy,
        ],
        axis=-1,
    )


def quat_to_rpy(quat: np.ndarray) -> np.ndarray:
    """(..., 4) quaternions w, x, y, z -> (..., 3) ZYX roll, pitch, yaw [rad] (pitch in [-pi/2, pi/2])."""
    q = np.asarray(quat, dtype=float)
    w, x, y, z = q[..., 0], q[..., 1], q[..., 2], q[..., 3]
    roll = np.arctan2(2 * (w * x + y * z), 1 - 2 * (x * x + y * y))
    pitch = np.arcsin(np.clip(2 * (w * y - z * x), -1.0, 1.0))
    yaw = np.arctan2(2 * (w * z + x * y), 1 - 2 * (y * y + z * z))
    return np.stack([roll, pitch, yaw], axis=-1)


def _step_rotations(quat: np.ndarray) -> np.ndarray:
    """(n-1, 3) rotation vectors [rad] from each orientation to the next, in the body (IMU) frame."""
    a, b = quat[:-1], quat[1:]
    aw, av = a[:, 0], -a[:, 1:]  # conjugate of a
    bw, bv = b[:, 0], b[:, 1:]
    w = aw * bw - np.sum(av * bv, axis=1)
    v = aw[:, None] * bv + bw[:, None] * av + np.cross(av, bv)
    v = np.where(w[:, None] < 0, -v, v)
    s = np.linalg.norm(v, axis=1)
    angle = 2 * np.arctan2(s, np.abs(w))
    return v * np.divide(angle, s, out=np.zeros_like(s), where=s > 0)[:, None]


# -- the in-memory type -----------------------------------------------------------------------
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
      meta: metadata; source: the file; sha256: its hash; warnings: what the reader found suspicious.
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
        return quat_to_rpy(self.quat)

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


# -- from columns to a checked recording --------------------------------------------------------
@dataclass
class _Table:
    """A file's columns before mapping: ``get(column, label)`` gives floats (NaN where empty/null) or raises for
    a non-numeric cell; ``sample(k)`` names sample k in messages."""

    where: str
    columns: list[str]
    n: int
    get: Callable[[str, str], np.ndarray]
    sample: Callable[[int], str]


def _build(
    table: _Table,
    cmap: ColumnMap,
    meta: dict[str, Any],
    source: str,
    sha256: str,
    warnings: list[str],
) -> RobotRecording:
    where = table.where
    present = set(table.columns)
    for f, spec in cmap.fields.items():
        if spec.column not in present:
            raise RecordingError(f"{where}: field {f} maps to column {spec.column}, which the file does not have")
    fields = cmap.resolve(table.columns)
    have = set(fields)
    n_wheels = 0
    while f"tau_cmd_{n_wheels}" in have:
        n_wheels += 1
    required = ["t", *[c for k in range(max(n_wheels, 1)) for c in (f"tau_cmd_{k}", f"q_{k}", f"qd_{k}")]]
    missing = [f for f in required if f not in have]
    if missing:
        found = ", ".join(table.columns[:16]) + (", ..." if len(table.columns) > 16 else "")
        raise RecordingError(
            f"{where}: missing column(s) {', '.join(missing)}; a robot recording needs t and tau_cmd_k, q_k, qd_k "
            f"per wheel k = 0, 1, ... (found {found or 'none'})"
            + ("; a motor recording (tau_cmd, q, qd)? use ballbot fit" if {"tau_cmd", "q", "qd"} <= present else "")
        )
    for f in fields:
        wf = wheel_field(f)
        if wf is not None and wf[1] >= n_wheels:
            raise RecordingError(
                f"{where}: {cmap.describe(f)} is for wheel {wf[1]}, but the wheel torques are tau_cmd_0..tau_cmd_"
                f"{n_wheels - 1} (wheel columns must be numbered 0, 1, ... without gaps)"
            )
    groups: dict[str, list[str]] = {g: wheel_columns(g, n_wheels) for g in WHEEL_GROUPS}
    groups.update(VECTOR_GROUPS)
    if not any(c in have for c in VECTOR_GROUPS["gyro"]):
        raise RecordingError(f"{where}: no gyro: need columns gyro_x, gyro_y, gyro_z (IMU rates, rad/s, IMU frame)")
    if not any(c in have for c in (*VECTOR_GROUPS["quat"], *VECTOR_GROUPS["rpy"])):
        raise RecordingError(
            f"{where}: no orientation: need columns quat_w, quat_x, quat_y, quat_z or roll, pitch, yaw (rad, ZYX)"
        )
    for g, cols in groups.items():
        got = [c for c in cols if c in have]
        if got and len(got) < len(cols):
            lacking = [c for c in cols if c not in have]
            raise RecordingError(
                f"{where}: missing column(s) {', '.join(lacking)} ({', '.join(got)} present; {g} needs all of "
                f"{', '.join(cols)})"
            )
    raw = {f: table.get(cmap.column(f), cmap.describe(f)) for f in fields}
    for f, a in raw.items():
        bad = np.flatnonzero(~np.isfinite(a))
        if bad.size:
            k = int(bad[0])
            raise RecordingError(
                f"{where}: {cmap.describe(f)} has {bad.size} NaN/inf/missing value(s), first at {table.sample(k)}"
                + (" (truncated file?)" if k == table.n - 1 else "")
            )
    if table.n < MIN_ROBOT_SAMPLES:
        raise RecordingError(f"{where}: only {table.n} samples; a robot recording needs at least {MIN_ROBOT_SAMPLES}")
    val = {f: (cmap.fields[f].apply(a) if f in cmap.fields else a) for f, a in raw.items()}
    for f, a in val.items():
        over = np.flatnonzero(~np.isfinite(a))
        if over.size:  # finite in the file, beyond float range after the map's scale
            raise RecordingError(
                f"{where}: {cmap.describe(f)} overflows after scaling at {table.sample(int(over[0]))} "
                "(scale too large?)"
            )
    t = val["t"]
    warnings = list(warnings) + _check_time(t, cmap.describe("t"), where, table.sample)

    def stack(g: str) -> np.ndarray | None:
        cols = groups[g]
        return np.stack([val[c] for c in cols], axis=1) if cols[0] in have else None

    gyro = stack("gyro")
    quat, rpy = stack("quat"), stack("rpy")
    if quat is not None:
        quat, note = _unit_quaternions(quat, where, table.sample)
        warnings += note
    quat_rpy = rpy_to_quat(rpy) if rpy is not None else None
    orientation = quat if quat is not None else quat_rpy
    ratio = _rate_ratio(t, orientation, gyro)
    if ratio is not None and 1 / RATIO_DEG[1] < ratio < 1 / RATIO_DEG[0]:
        raise RecordingError(
            f"{where}: gyro rates are {1 / ratio:.0f}x the rotation rate of the recorded orientation: the gyro "
            "looks like deg/s, convert to rad/s (scale 0.017453292519943295)"
        )
    if rpy is not None:
        ratio_rpy = ratio if quat is None else _rate_ratio(t, quat_rpy, gyro)
        _check_euler(rpy, ratio_rpy, cmap, where)
        if quat is not None:
            _check_agree(quat, quat_rpy, where, table.sample)
    elif ratio is not None and RATIO_DEG[0] < ratio < RATIO_DEG[1]:
        raise RecordingError(
            f"{where}: the quaternion turns {ratio:.0f}x faster than the gyro integrates (gyro scaled down?)"
        )
    q, qd = stack("q"), stack("qd")
    for k in range(n_wheels):
        _check_wheel(t, q[:, k], qd[:, k], cmap.describe(f"q_{k}"), cmap.describe(f"qd_{k}"), where, table.sample)
    acc = stack("acc")
    if acc is not None:
        norm = float(np.median(np.linalg.norm(acc, axis=1)))
        if ACC_IN_G[0] < norm < ACC_IN_G[1]:
            raise RecordingError(
                f"{where}: the median |acc| is {norm:.3g}, about 1 g: acc looks like g, convert to m/s^2 "
                "(scale 9.80665)"
            )
    arms = {f[len(ARM_PREFIX) :]: val[f] for f in fields if f.startswith(ARM_PREFIX)}
    meta = dict(meta)
    meta["orientation_source"] = "quat" if quat is not None else "rpy"
    if cmap.fields:
        meta["column_map"] = cmap.to_json()
    return RobotRecording(
        t=t,
        tau_cmd=stack("tau_cmd"),
        q=q,
        qd=qd,
        gyro=gyro,
        quat=orientation,
        acc=acc,
        tau_meas=stack("tau_meas"),
        xy=stack("xy"),
        vxy=stack("vxy"),
        cmd_vel=stack("cmd_vel"),
        arms=arms or None,
        meta=meta,
        source=source,
        sha256=sha256,
        warnings=warnings,
    )


def _check_time(t: np.ndarray, label: str, where: str, sample: Callable[[int], str]) -> list[str]:
    dt = np.diff(t)
    back = np.flatnonzero(dt < 0)
    if back.size:
        i = int(back[0]) + 1
        raise RecordingError(f"{where}: time goes backwards at {sample(i)} (t={t[i]:.9g} s after {t[i - 1]:.9g} s)")
    dup = np.flatnonzero(dt == 0)
    if dup.size:
        i = int(dup[0]) + 1
        raise RecordingError(f"{where}: duplicate time at {sample(i)} (t={t[i]:.9g} s)")
    tm = timing(t)
    period = tm["median_dt"]
    lo, hi = PERIOD_RANGE_S
    if period > hi:
        raise RecordingError(
            f"{where}: median step period is {period:g} ({label}); expected {lo * 1e3:g} ms..{hi * 1e3:g} ms in "
            "seconds (is t in ms?)"
        )
    if period < lo:
        raise RecordingError(
            f"{where}: median step period is {period:g} s ({label}); expected {lo * 1e3:g} ms..{hi * 1e3:g} ms "
            "(is t in a wrong unit?)"
        )
    out = []
    if tm["jittered"]:
        out.append(
            f"{where}: jittered time stamps: {1 / period:.4g} Hz median rate ({period * 1e3:.3g} ms), interval std "
            f"{tm['jitter']:.0%} of the median (above {JITTER_WARN:.0%}: a software-timed loop?)"
        )
    gaps = np.flatnonzero(dt > GAP_WARN * period)
    if gaps.size:
        i = int(np.argmax(dt))
        out.append(
            f"{where}: {gaps.size} time gap(s) longer than {GAP_WARN:g} median periods, the longest {dt[i]:.3g} s "
            f"at t={t[i]:.9g} s (steps lost?)"
        )
    return out


def _unit_quaternions(quat: np.ndarray, where: str, sample: Callable[[int], str]) -> tuple[np.ndarray, list[str]]:
    norm = np.linalg.norm(quat, axis=1)
    bad = np.flatnonzero(norm < MIN_QUAT_NORM)
    if bad.size:
        k = int(bad[0])
        raise RecordingError(
            f"{where}: quaternion norm is {norm[k]:.3g} at {sample(k)} ({bad.size} sample(s) under "
            f"{MIN_QUAT_NORM:g}): a zero or unset orientation; expected unit quaternions w, x, y, z"
        )
    off = np.abs(norm - 1.0) > 1e-9  # rows already unit are kept bit for bit (exact round trips)
    out = quat.copy()
    out[off] /= norm[off, None]
    notes = []
    if np.any(np.abs(norm - 1.0) > 0.01):
        notes.append(
            f"{where}: quaternions normalised (norm {norm.min():.3g}..{norm.max():.3g} in the file; expected 1)"
        )
    return out, notes


def _block_ratio(travel: np.ndarray, expected: np.ndarray, motion: float) -> float | None:
    """Median over blocks of RATIO_BLOCK steps of |sum travel| / |sum expected|, over blocks where both exceed
    ``motion``; None when fewer than 3 blocks move. Inputs (m, d) per step."""
    nb = travel.shape[0] // RATIO_BLOCK
    if nb < 3:
        return None
    d = travel.shape[1]
    tb = np.linalg.norm(travel[: nb * RATIO_BLOCK].reshape(nb, RATIO_BLOCK, d).sum(axis=1), axis=1)
    eb = np.linalg.norm(expected[: nb * RATIO_BLOCK].reshape(nb, RATIO_BLOCK, d).sum(axis=1), axis=1)
    moving = (tb > motion) & (eb > motion)
    if np.count_nonzero(moving) < 3:
        return None
    return float(np.median(tb[moving] / eb[moving]))


def _rate_ratio(t: np.ndarray, quat: np.ndarray, gyro: np.ndarray) -> float | None:
    """How much faster the orientation turns than the gyro integrates (1 when both are radians)."""
    dt = np.diff(t)[:, None]
    return _block_ratio(_step_rotations(quat), 0.5 * (gyro[1:] + gyro[:-1]) * dt, motion=0.02)


def _check_euler(rpy: np.ndarray, ratio: float | None, cmap: ColumnMap, where: str) -> None:
    """Degrees read as radians: |pitch| beyond pi/2, |roll| beyond 1.6 rad in many samples (unless the gyro
    confirms radians: an IMU mounted upside down), or angles turning ~57x faster than the gyro integrates."""
    n = rpy.shape[0]
    few = max(5, n // 100)
    consistent = ratio is not None and 0.5 < ratio < 2.0
    for col, name in ((1, "pitch"), (0, "roll")):
        a = np.abs(rpy[:, col])
        count = int(np.count_nonzero(a > TILT_DEGREES))
        if count > few and not (name == "roll" and consistent):
            raise RecordingError(
                f"{where}: {name} looks like degrees: |{name}| exceeds {TILT_DEGREES:g} rad in {count} of {n} "
                f"samples (peak {a.max():.4g}, {cmap.describe(name)}); a balancing robot stays near upright: "
                "convert to rad (scale 0.017453292519943295)"
            )
    if ratio is not None and RATIO_DEG[0] < ratio < RATIO_DEG[1]:
        raise RecordingError(
            f"{where}: roll/pitch/yaw turn {ratio:.0f}x faster than the gyro integrates: they look like degrees, "
            "convert to rad (scale 0.017453292519943295)"
        )


def _check_agree(quat: np.ndarray, quat_rpy: np.ndarray, where: str, sample: Callable[[int], str]) -> None:
    """A file with both a quaternion and Euler angles: they must describe the same orientation."""
    angle = 2 * np.arccos(np.clip(np.abs(np.sum(quat * quat_rpy, axis=1)), 0.0, 1.0))
    median = float(np.median(angle))
    if median > 0.1:
        k = int(np.argmax(angle))
        raise RecordingError(
            f"{where}: quat_w..quat_z and roll/pitch/yaw disagree by {median:.3g} rad (median; {angle[k]:.3g} rad at "
            f"{sample(k)}): quaternion columns in x, y, z, w order, or angles not ZYX (R = Rz(yaw) Ry(pitch) Rx(roll))?"
        )


def _check_wheel(t: np.ndarray, q: np.ndarray, qd: np.ndarray, q_label: str, qd_label: str, where: str, sample) -> None:
    dt = np.diff(t)
    step = np.diff(q)
    integral = 0.5 * (qd[1:] + qd[:-1]) * dt
    ratio = _block_ratio(np.abs(step)[:, None], np.abs(integral)[:, None], motion=0.05)
    if ratio is not None and RATIO_DEG[0] < ratio < RATIO_DEG[1]:
        raise RecordingError(
            f"{where}: {q_label} changes {ratio:.0f}x faster than the integral of {qd_label}: q looks like degrees, "
            "convert to rad"
        )
    if ratio is not None and 1 / RATIO_DEG[1] < ratio < 1 / RATIO_DEG[0]:
        raise RecordingError(
            f"{where}: {q_label} changes {1 / ratio:.0f}x slower than the integral of {qd_label}: qd looks like "
            "deg/s, convert to rad/s"
        )
    allowed = 3.0 * np.maximum(np.abs(qd[1:]), np.abs(qd[:-1])) * dt + 0.5
    jumps = np.flatnonzero((np.abs(step) > math.pi) & (np.abs(step) > allowed))
    if jumps.size:
        i = int(jumps[0]) + 1
        raise RecordingError(
            f"{where}: {q_label} jumps by {step[i - 1]:.4g} rad at {sample(i)}, far more than {qd_label} allows: a "
            "wrapped angle (q must be unwrapped) or a corrupt reading"
        )


# -- CSV ------------------------------------------------------------------------------------------
def _read_text(path: Path, kind: str) -> str:
    if not path.exists():
        raise RecordingError(f"{path}: no such file")
    if path.is_dir():
        raise RecordingError(f"{path}: is a directory, expected a {kind} file")
    try:
        return path.read_bytes().decode("utf-8-sig")
    except UnicodeDecodeError:
        raise RecordingError(f"{path}: not a UTF-8 text {kind} file") from None


def read_robot_csv(path: str | Path, columns: str | Path | ColumnMap | Mapping | None = None) -> RobotRecording:
    """A robot recording from CSV (a native file, or a foreign log through the column map ``columns``)."""
    path = Path(path)
    cmap = as_column_map(columns)
    text = _read_text(path, "CSV")
    lines = text.splitlines()
    header_meta = _parse_meta([ln for ln in lines if ln.startswith("#")])
    body_lines = [i + 1 for i, ln in enumerate(lines) if ln.strip() and not ln.startswith("#")]
    if not body_lines:
        raise RecordingError(f"{path}: empty file (no header, no samples)")
    try:
        names = [c.strip() for c in next(csv.reader([lines[body_lines[0] - 1]]))]
    except csv.Error as exc:
        raise RecordingError(f"{path}: cannot parse the CSV header ({exc})") from None
    repeated = sorted({c for c in names if c and names.count(c) > 1})
    if repeated:
        raise RecordingError(f"{path}: column(s) {', '.join(repeated)} appear more than once in the header")
    if len(body_lines) == 1:
        raise RecordingError(f"{path}: header only, no samples")
    body = "\n".join(lines[i - 1] for i in body_lines)
    try:
        df = pd.read_csv(io.StringIO(body), skipinitialspace=True, index_col=False, dtype=str, keep_default_na=False)
    except (pd.errors.ParserError, ValueError) as exc:
        first = str(exc).strip().splitlines()[0] if str(exc).strip() else type(exc).__name__

        def file_line(m: re.Match) -> str:  # pandas counts the lines it was given: name the file's line
            k = int(m.group(1))
            return f"file line {body_lines[k - 1]}" if 0 < k <= len(body_lines) else m.group(0)

        detail = re.sub(r"line (\d+)", file_line, first)
        raise RecordingError(f"{path}: cannot parse CSV ({detail})") from None
    df.columns = [str(c).strip() for c in df.columns]
    file_lines = np.asarray(body_lines[1:], dtype=int)
    if len(df) != file_lines.size:
        raise RecordingError(
            f"{path}: {file_lines.size} data lines but {len(df)} rows parsed (a quoted field spanning lines?)"
        )

    def sample(k: int) -> str:
        return f"sample {k} (file line {int(file_lines[k])})"

    def get(column: str, label: str) -> np.ndarray:
        cells = np.char.strip(df[column].to_numpy(dtype=str))
        try:  # numpy parses like float(): exact, and nan/inf are numbers (the finite check names them)
            return np.where(cells == "", "nan", cells).astype(float)
        except ValueError:
            for k, cell in enumerate(cells):
                try:
                    float(cell or "nan")
                except ValueError:
                    raise RecordingError(f"{path}: {label} at {sample(k)} is not a number ({str(cell)!r})") from None
            raise  # pragma: no cover - numpy and float() agree

    table = _Table(str(path), [c for c in df.columns if c], len(df), get, sample)
    meta = {**header_meta, **cmap.meta}
    return _build(table, cmap, meta, str(path), sha256_file(path), [])


def _writable_meta(meta: Mapping[str, Any]) -> dict[str, Any]:
    return {k: v for k, v in meta.items() if k not in _DERIVED_META}


def write_robot_csv(rec: RobotRecording, path: str | Path) -> Path:
    """Write ``rec`` as a native robot CSV (``# key: value`` metadata, then the columns; floats exact)."""
    path = Path(path)
    cols = columns_of(rec)
    names = list(cols)
    data = np.stack([cols[c] for c in names], axis=1).tolist()
    with open(path, "w", newline="") as f:
        for key, value in _writable_meta(rec.meta).items():
            f.write(f"# {key}: {json.dumps(value, sort_keys=True)}\n")
        writer = csv.writer(f, lineterminator="\n")
        writer.writerow(names)
        f.writelines(",".join(map(repr, row)) + "\n" for row in data)
    return path


# -- MCAP -----------------------------------------------------------------------------------------
def _floats(name: str, value: Any, size: int | None) -> list[float | None]:
    a = np.asarray(value, dtype=float).ravel()
    if size is not None and a.size != size:
        raise ValueError(f"RobotMcapRecorder.step: {name} has {a.size} values, expected {size}")
    return [float(v) if math.isfinite(v) else None for v in a.tolist()]


class RobotMcapRecorder:
    """Streaming MCAP writer of a robot run: one ``ballbot.RobotStep`` message per :meth:`step` on
    ``/robot/step``, metadata ``ballbot.robot_recording`` first, ``ballbot.robot_run_end`` on :meth:`close`.

    The open chunk is closed and the file flushed at least every ``flush_interval`` seconds (and whenever a
    chunk reaches ``chunk_size`` bytes), so a killed run keeps what was written up to then. As a context
    manager it closes with status ``complete``, ``interrupted`` (KeyboardInterrupt) or ``aborted`` (another
    exception). Non-finite values are written as null (the reader names them).
    """

    def __init__(
        self,
        path: str | Path,
        meta: Mapping[str, Any],
        chunk_size: int = 32 * 1024,
        flush_interval: float = 0.25,
        start_unix_ns: int | None = None,
    ):
        from mcap.writer import CompressionType, IndexType, Writer

        self.path = Path(path)
        self.start_unix_ns = int(time.time_ns() if start_unix_ns is None else start_unix_ns)
        self.flush_interval = float(flush_interval)
        self._file: BinaryIO = open(self.path, "wb")
        self._w = Writer(
            self._file,
            chunk_size=chunk_size,
            compression=CompressionType.ZSTD,
            index_types=IndexType.CHUNK | IndexType.METADATA | IndexType.ATTACHMENT,
        )
        self._w.start(profile="", library="ballbot-sysid")
        record = {"tool_version": tool_version(), **meta, "start_unix_ns": self.start_unix_ns, "format": ROBOT_FORMAT}
        self._w.add_metadata(ROBOT_METADATA, {k: json.dumps(v) for k, v in record.items()})
        schema = self._w.register_schema(ROBOT_SCHEMA, "jsonschema", json.dumps(ROBOT_STEP_SCHEMA).encode())
        self._channel = self._w.register_channel(ROBOT_TOPIC, "json", schema)
        self._file.flush()
        self._last_flush = time.perf_counter()
        self._closed = False
        self.n_wheels: int | None = None
        self.steps = 0

    def step(
        self,
        t: float,
        tau_cmd,
        q,
        qd,
        gyro,
        quat=None,
        rpy=None,
        acc=None,
        tau_meas=None,
        xy=None,
        vxy=None,
        cmd_vel=None,
        arms: Mapping[str, float] | None = None,
    ) -> None:
        """Write one control step (t [s]; arrays per wheel of the first step's length; see the schema)."""
        if self._closed:
            return
        cmd = _floats("tau_cmd", tau_cmd, self.n_wheels)
        if self.n_wheels is None:
            if not cmd:
                raise ValueError("RobotMcapRecorder.step: tau_cmd is empty; expected one value per wheel")
            self.n_wheels = len(cmd)
        if quat is None and rpy is None:
            raise ValueError("RobotMcapRecorder.step: give quat (w, x, y, z) or rpy (roll, pitch, yaw)")
        w = self.n_wheels
        msg: dict[str, Any] = {
            "t": float(t),
            "tau_cmd": cmd,
            "q": _floats("q", q, w),
            "qd": _floats("qd", qd, w),
            "gyro": _floats("gyro", gyro, 3),
        }
        for name, value, size in (
            ("quat", quat, 4),
            ("rpy", rpy, 3),
            ("acc", acc, 3),
            ("tau_meas", tau_meas, w),
            ("xy", xy, 2),
            ("vxy", vxy, 2),
            ("cmd_vel", cmd_vel, 3),
        ):
            if value is not None:
                msg[name] = _floats(name, value, size)
        if arms is not None:
            msg["arms"] = {str(k): (float(v) if math.isfinite(float(v)) else None) for k, v in arms.items()}
        ns = max(0, self.start_unix_ns + round(float(t) * 1e9)) if math.isfinite(float(t)) else self.start_unix_ns
        if not math.isfinite(msg["t"]):
            msg["t"] = None
        self._w.add_message(self._channel, ns, _DUMPS(msg).encode(), ns)
        self.steps += 1
        now = time.perf_counter()
        if now - self._last_flush >= self.flush_interval:
            self.flush(now)

    def flush(self, now: float | None = None) -> None:
        """Close the open chunk and flush the file to the OS."""
        if self._closed:
            return
        self._w.flush()
        self._last_flush = time.perf_counter() if now is None else now

    def close(self, end: Mapping[str, Any] | None = None) -> None:
        """Write the run-end record (``status`` complete, aborted, interrupted or error; ``steps``; whatever
        ``end`` adds) and the summary, and close the file. Later calls do nothing."""
        if self._closed:
            return
        record = {"status": "complete", "steps": self.steps, **(end or {})}
        if record["status"] not in END_STATUSES:
            raise ValueError(f"RobotMcapRecorder.close: status {record['status']!r}; expected one of {END_STATUSES}")
        try:
            self._w.flush()
            self._w.add_metadata(ROBOT_END_METADATA, {k: json.dumps(v) for k, v in record.items()})
            self._w.finish()
        finally:
            self._closed = True
            self._file.close()

    @property
    def closed(self) -> bool:
        return self._closed

    def __enter__(self) -> RobotMcapRecorder:
        return self

    def __exit__(self, kind, exc, tb) -> None:
        if kind is None:
            self.close()
        else:
            status = "interrupted" if issubclass(kind, KeyboardInterrupt) else "aborted"
            self.close({"status": status, "message": f"{kind.__name__}: {exc}"[:500]})


def write_robot_mcap(rec: RobotRecording, path: str | Path) -> Path:
    """Write ``rec`` as a robot MCAP (one message per sample; floats exact, orientation as quaternions)."""
    meta = _writable_meta(rec.meta)
    start = meta.pop("start_unix_ns", None)
    meta.pop("format", None)
    end = rec.meta.get("run_end")
    recorder = RobotMcapRecorder(
        path, meta, flush_interval=math.inf, start_unix_ns=start if isinstance(start, int) else None
    )
    opt = {k: getattr(rec, k) for k in ("acc", "tau_meas", "xy", "vxy", "cmd_vel")}
    for k in range(rec.n):
        recorder.step(
            rec.t[k],
            rec.tau_cmd[k],
            rec.q[k],
            rec.qd[k],
            rec.gyro[k],
            quat=rec.quat[k],
            arms=None if rec.arms is None else {j: a[k] for j, a in rec.arms.items()},
            **{name: None if a is None else a[k] for name, a in opt.items()},
        )
    recorder.close(dict(end) if isinstance(end, Mapping) and end.get("status") in END_STATUSES else None)
    return Path(path)


def _flatten(messages: list, where: str) -> dict[str, list]:
    """Step messages -> flat columns (``tau_cmd: [a, b]`` -> ``tau_cmd_0, tau_cmd_1``); absent values None."""
    n = len(messages)
    cols: dict[str, list] = {}
    sizes: dict[str, int] = {}

    def put(name: str, i: int, value: Any, what: str) -> None:
        if value is not None and (isinstance(value, bool) or not isinstance(value, (int, float))):
            raise RecordingError(f"{where}: message {i}: {what} is {value!r}, not a number")
        cols.setdefault(name, [None] * n)[i] = value

    for i, m in enumerate(messages):
        if not isinstance(m, dict):
            raise RecordingError(f"{where}: message {i} on {ROBOT_TOPIC} is not a JSON object")
        for key, value in m.items():
            if key == "t":
                put("t", i, value, "t")
            elif key in WHEEL_GROUPS or key in VECTOR_GROUPS:
                if not isinstance(value, list):
                    raise RecordingError(f"{where}: message {i}: {key} is {value!r}, expected a list of numbers")
                expect = sizes.setdefault(key, len(VECTOR_GROUPS[key]) if key in VECTOR_GROUPS else len(value))
                if len(value) != expect:
                    raise RecordingError(f"{where}: message {i}: {key} has {len(value)} values, expected {expect}")
                names = VECTOR_GROUPS[key] if key in VECTOR_GROUPS else wheel_columns(key, expect)
                for j, (name, v) in enumerate(zip(names, value)):
                    put(name, i, v, f"{key}[{j}]")
            elif key == "arms":
                if not isinstance(value, dict):
                    raise RecordingError(f"{where}: message {i}: arms is {value!r}, expected an object")
                for joint, v in value.items():
                    put(ARM_PREFIX + str(joint), i, v, f"arms[{joint!r}]")
            # other keys: later format versions; ignored
    return cols


def read_robot_mcap(path: str | Path, columns: str | Path | ColumnMap | Mapping | None = None) -> RobotRecording:
    """A robot recording from MCAP (``/robot/step`` messages). A cut-off file or a run without its end record
    is read up to its last complete chunk, with a warning."""
    path = Path(path)
    cmap = as_column_map(columns)
    raw = read_mcap_raw(path)
    steps = [ch.topic for ch in raw["channels"].values() if _schema_name(raw, ch) == ROBOT_SCHEMA]
    topic = steps[0] if steps else ROBOT_TOPIC
    meta0 = raw["metadata"].get(ROBOT_METADATA)
    messages = raw["messages"].get(topic, [])
    if meta0 is None and not steps:
        if raw["truncated"] and not raw["messages"]:
            raise RecordingError(f"{path}: truncated MCAP with no complete data ({raw['truncated_reason']})")
        if "ballbot.recording" in raw["metadata"]:
            raise RecordingError(f"{path}: a motor recording (ballbot log), not a robot recording; use ballbot fit")
        raise RecordingError(f"{path}: MCAP has no {ROBOT_SCHEMA} messages; not a robot recording")
    if not messages:
        what = "truncated before the first flushed data chunk" if raw["truncated"] else f"no messages on {topic}"
        raise RecordingError(f"{path}: {what}; nothing to read")
    where = str(path)
    warnings = []
    meta = dict(meta0 or {})
    meta["truncated"] = raw["truncated"]
    if raw["truncated"]:
        meta["truncated_reason"] = raw["truncated_reason"]
        warnings.append(f"{where}: truncated recording ({raw['truncated_reason']}); the end is missing")
    end = raw["metadata"].get(ROBOT_END_METADATA)
    if end is None:
        warnings.append(f"{where}: no run-end record: the run did not close cleanly (killed?)")
    else:
        meta["run_end"] = end
        status = str(end.get("status", "complete"))
        if status != "complete":
            detail = str(end.get("message", "")).strip()
            warnings.append(f"{where}: the run ended {status!r}" + (f": {detail}" if detail else ""))
    flat = _flatten(messages, where)

    def get(column: str, label: str) -> np.ndarray:
        return np.array([np.nan if v is None else v for v in flat[column]], dtype=float)

    def sample(k: int) -> str:
        return f"sample {k}"

    table = _Table(where, list(flat), len(messages), get, sample)
    return _build(table, cmap, {**meta, **cmap.meta}, where, sha256_file(path), warnings)


def _schema_name(raw: Mapping[str, Any], channel) -> str:
    schema = raw["schemas"].get(channel.schema_id)
    return schema.name if schema is not None else ""


# -- any file -------------------------------------------------------------------------------------
def load_robot_recording(path: str | Path, columns: str | Path | ColumnMap | Mapping | None = None) -> RobotRecording:
    """Read a robot recording by suffix (``.csv``, ``.mcap``), through the column map ``columns`` if given."""
    path = Path(path)
    suffix = path.suffix.lower()
    if suffix == ".csv":
        return read_robot_csv(path, columns)
    if suffix == ".mcap":
        return read_robot_mcap(path, columns)
    if not path.exists():
        raise RecordingError(f"{path}: no such file")
    raise RecordingError(f"{path}: unknown robot recording type {suffix or '(no suffix)'}; expected .csv or .mcap")


def is_robot_recording(path: str | Path) -> bool:
    """True for a robot recording (CSV header with ``tau_cmd_0``; MCAP with the robot schema or metadata), False
    for a motor recording and for anything unreadable. Reads only the start of the file."""
    path = Path(path)
    try:
        suffix = path.suffix.lower()
        if suffix == ".csv":
            with open(path, "rb") as f:
                head = f.read(1 << 20).decode("utf-8-sig", errors="replace")
            for line in head.splitlines():
                if line.strip() and not line.startswith("#"):
                    return "tau_cmd_0" in [c.strip() for c in next(csv.reader([line]))]
            return False
        if suffix == ".mcap":
            from mcap.records import Channel, Message, Metadata, Schema
            from mcap.stream_reader import StreamReader

            with open(path, "rb") as f:
                for k, rec in enumerate(StreamReader(f, validate_crcs=False).records):
                    if isinstance(rec, Metadata) and rec.name == ROBOT_METADATA:
                        return True
                    if isinstance(rec, Schema) and rec.name == ROBOT_SCHEMA:
                        return True
                    if isinstance(rec, Message) or (isinstance(rec, Channel) and k > 10_000):
                        return False
            return False
    except Exception:  # unreadable, not MCAP, cut off: not a robot recording we can tell
        return False
    return False
