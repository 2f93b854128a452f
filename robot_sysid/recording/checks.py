"""From a file's columns to a checked robot recording: the column set, the values, the time base, the units.

A reader hands :func:`build_recording` a :class:`Table` (its columns under the file's names) and a
:class:`~robot_sysid.recording.columns.ColumnMap`; what cannot be a robot recording (a missing
column, a non-finite value, time going backwards, degrees read as radians, g read as m/s^2) is one
:class:`~tribology.errors.RecordingError` naming the column and the sample; what is only suspicious comes
back as the recording's warnings. SI units, radians.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np

from model_gen.rotations import quats_from_euler_zyx, step_rotation_vectors
from robot_sysid.recording.columns import (
    ARM_PREFIX,
    ORIENTATION,
    VECTOR_GROUPS,
    WHEEL_GROUPS,
    ColumnMap,
    wheel_columns,
    wheel_field,
)
from robot_sysid.recording.derive import HOW_GYRO, angle_rates, body_rates, how_rate
from robot_sysid.recording.recording import DERIVED_KEY, JITTER_WARN, RobotRecording, timing
from sysid.recording.sanity import check_time_order
from tribology.errors import RecordingError

MIN_ROBOT_SAMPLES = 200
PERIOD_RANGE_S = (0.5e-3, 0.1)  # median control period: 2 kHz .. 10 Hz
GAP_WARN = 5.0  # median periods: a longer interval is reported as a time gap
MIN_QUAT_NORM = 0.5  # below: a zero or unset quaternion, not a rounding error
TILT_DEGREES = 1.6  # rad: |roll| or |pitch| above this in many samples is degrees (or an upside-down IMU)
RATIO_DEG = (40.0, 80.0)  # a rate ratio in this band is a degrees/radians mix-up (57.3)
RATIO_BLOCK = 50  # samples per block of the rate comparisons
ACC_IN_G = (0.5, 2.0)  # median |acc| in this band is g, not m/s^2
QUAT_NORM_TOL = 0.25  # |norm - 1| above this (and over MIN_QUAT_NORM): not a rounding error, refused
ORDER_AGREE = (0.8, 0.95)  # gyro/orientation direction agreement: below as read, above reordered: x, y, z, w order
UPRIGHT_COS = 0.7  # cos(tilt) above this (~45 deg): upright (the order check when nothing moves)
ABSURD_DEFAULT = 1e6  # |value| [SI] beyond any real robot and any unit mix-up: a corrupt sample
ABSURD = {"t": 1e19, "q": 1e12}  # field group -> its bound: unix time in ns; long runs' unwrapped angles


@dataclass
class Table:
    """A file's columns before mapping: ``get(column, label)`` gives floats (NaN where empty/null) or raises for
    a non-numeric cell; ``sample(k)`` names sample k in messages."""

    where: str
    columns: list[str]
    n: int
    get: Callable[[str, str], np.ndarray]
    sample: Callable[[int], str]
    hint: str = ""  # what the reader suspects when columns are missing (a wrong separator)


def build_recording(
    table: Table, cmap: ColumnMap, meta: dict[str, Any], source: str, sha256: str, warnings: list[str]
) -> RobotRecording:
    """The checked recording of ``table`` read through ``cmap``; ``warnings``: the reader's own, kept first."""
    where = table.where
    fields, n_wheels, groups = _fields(table, cmap)
    have = set(fields)
    val = _values(table, cmap, fields)
    t = val["t"]
    warnings = list(warnings) + _check_step_times(t, cmap.describe("t"), where, table.sample)
    meta = dict(meta)
    derived = _file_derived(meta.pop(DERIVED_KEY, None))
    consts = {f: spec.constant for f, spec in cmap.fields.items() if spec.constant is not None}
    derived.update({f: f"constant {c:g} (column map)" for f, c in consts.items()})

    def stack(g: str) -> np.ndarray | None:
        cols = groups[g]
        return np.stack([val[c] for c in cols], axis=1) if cols[0] in have else None

    gyro_derived = [f for f in VECTOR_GROUPS["gyro"] if cmap.fields.get(f) and cmap.fields[f].derive]
    gyro = None if gyro_derived else stack("gyro")
    orientation, quat_recorded, notes = _orientation(t, stack("quat"), stack("rpy"), gyro, cmap, table)
    warnings += notes
    if gyro_derived:
        rates = body_rates(t, orientation)
        for f in gyro_derived:
            val[f] = rates[:, VECTOR_GROUPS["gyro"].index(f)]
            derived[f] = HOW_GYRO
        gyro = stack("gyro")
    for f, spec in cmap.fields.items():
        if spec.derive is not None and spec.derive != ORIENTATION:
            val[f] = angle_rates(t, val[spec.derive])
            derived[f] = how_rate(spec.derive)
    warnings += _check_signals(val, fields, cmap, where)
    q, qd = stack("q"), stack("qd")
    for k in range(n_wheels):
        if f"qd_{k}" not in derived:  # a rate derived from its angle agrees with it by construction
            _check_wheel(t, q[:, k], qd[:, k], cmap.describe(f"q_{k}"), cmap.describe(f"qd_{k}"), where, table.sample)
    acc = stack("acc")
    if acc is not None:
        _check_acc(acc, where)
    arms = {f[len(ARM_PREFIX) :]: val[f] for f in fields if f.startswith(ARM_PREFIX)}
    meta["orientation_source"] = "quat" if quat_recorded else "rpy"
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
        derived=derived,
    )


def _file_derived(value: Any) -> dict[str, str]:
    """The derived fields a file's metadata names (written from an earlier derivation), else none."""
    if isinstance(value, dict) and all(isinstance(k, str) and isinstance(v, str) for k, v in value.items()):
        return dict(value)
    return {}


def _file_has(table: Table) -> str:
    """The file's columns for a message (the first 16), with the reader's separator hint if any."""
    found = ", ".join(table.columns[:16]) + (", ..." if len(table.columns) > 16 else "")
    return f"the file has {found or 'no columns'}" + (f"; {table.hint}" if table.hint else "")


def _fields(table: Table, cmap: ColumnMap) -> tuple[list[str], int, dict[str, list[str]]]:
    """The fields the file provides through ``cmap``, the number of wheels and each group's columns; raises for a
    mapped column the file lacks, a missing required column, a gap in the wheel numbering or a partial group."""
    where = table.where
    present = set(table.columns)
    for f, spec in cmap.read_fields().items():
        if spec.column not in present:
            raise RecordingError(
                f"{where}: field {f} maps to column {spec.column}, which the file does not have ({_file_has(table)})"
            )
    fields = cmap.resolve(table.columns)
    have = set(fields)
    for f, spec in cmap.fields.items():
        if spec.derive is not None and spec.derive != ORIENTATION and spec.derive not in have:
            raise RecordingError(f"{where}: field {f} is derived from {spec.derive}, which the file does not provide")
    n_wheels = 0
    while f"tau_cmd_{n_wheels}" in have:
        n_wheels += 1
    required = ["t", *[c for k in range(max(n_wheels, 1)) for c in (f"tau_cmd_{k}", f"q_{k}", f"qd_{k}")]]
    missing = [f for f in required if f not in have]
    if missing:
        raise RecordingError(
            f"{where}: missing column(s) {', '.join(missing)}; a robot recording needs t and tau_cmd_k, q_k, qd_k "
            f"per wheel k = 0, 1, ... ({_file_has(table)})"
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
        raise RecordingError(
            f"{where}: no gyro: need columns gyro_x, gyro_y, gyro_z (IMU rates, rad/s, IMU frame), or a column map "
            'deriving them from the orientation ("gyro_x": {"derive": "orientation"}, ...) '
            f"({_file_has(table)})"
        )
    if not any(c in have for c in (*VECTOR_GROUPS["quat"], *VECTOR_GROUPS["rpy"])):
        raise RecordingError(
            f"{where}: no orientation: need columns quat_w, quat_x, quat_y, quat_z or roll, pitch, yaw (rad, ZYX) "
            f"({_file_has(table)})"
        )
    for g, cols in groups.items():
        got = [c for c in cols if c in have]
        if got and len(got) < len(cols):
            lacking = [c for c in cols if c not in have]
            raise RecordingError(
                f"{where}: missing column(s) {', '.join(lacking)} ({', '.join(got)} present; {g} needs all of "
                f"{', '.join(cols)})"
            )
    return fields, n_wheels, groups


def _values(table: Table, cmap: ColumnMap, fields: list[str]) -> dict[str, np.ndarray]:
    """Each field's values in SI units (the map's scale, sign and offset applied); raises for a NaN, inf or empty
    cell, too few samples, or a value the scale carries beyond float range."""
    where = table.where
    spec = cmap.fields
    raw = {f: table.get(cmap.column(f), cmap.describe(f)) for f in fields if f not in spec or spec[f].column}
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
    val = {f: (spec[f].apply(a) if f in spec else a) for f, a in raw.items()}
    val.update({f: np.full(table.n, s.constant) for f, s in spec.items() if s.constant is not None})
    for f, a in val.items():
        over = np.flatnonzero(~np.isfinite(a))
        if over.size:  # finite in the file, beyond float range after the map's scale
            raise RecordingError(
                f"{where}: {cmap.describe(f)} overflows after scaling at {table.sample(int(over[0]))} "
                "(scale too large?)"
            )
    for f, a in val.items():
        bound = ABSURD.get(wheel_field(f)[0] if wheel_field(f) else f, ABSURD_DEFAULT)
        big = np.flatnonzero(np.abs(a) > bound)
        if big.size:
            k = int(big[0])
            raise RecordingError(
                f"{where}: {cmap.describe(f)} is {a[k]:.6g} at {table.sample(k)} ({big.size} sample(s) beyond "
                f"+-{bound:g}, absurd for a robot in SI units): a corrupt sample or a wrong scale"
            )
    return val


def _orientation(
    t: np.ndarray,
    quat: np.ndarray | None,
    rpy: np.ndarray | None,
    gyro: np.ndarray | None,
    cmap: ColumnMap,
    table: Table,
) -> tuple[np.ndarray, bool, list[str]]:
    """The (n, 4) orientation (the recorded quaternions, normalised, else those of roll/pitch/yaw), whether the
    file recorded quaternions, and notes; raises for degrees, deg/s and a quaternion that disagrees with the
    gyro or with the file's Euler angles. ``gyro`` None (to be derived from the orientation): the checks against
    the gyro are skipped."""
    where, sample = table.where, table.sample
    notes: list[str] = []
    if quat is not None:
        quat, notes = _unit_quaternions(quat, where, sample)
        if rpy is None:  # with Euler angles too, _check_agree names a wrong order
            _check_quat_order(t, quat, gyro, where)
    quat_rpy = quats_from_euler_zyx(rpy) if rpy is not None else None
    orientation = quat if quat is not None else quat_rpy
    ratio = _rate_ratio(t, orientation, gyro) if gyro is not None else None
    if ratio is not None and 1 / RATIO_DEG[1] < ratio < 1 / RATIO_DEG[0]:
        raise RecordingError(
            f"{where}: gyro rates are {1 / ratio:.0f}x the rotation rate of the recorded orientation: the gyro "
            "looks like deg/s, convert to rad/s (scale 0.017453292519943295)"
        )
    if rpy is not None:
        ratio_rpy = ratio if quat is None or gyro is None else _rate_ratio(t, quat_rpy, gyro)
        _check_euler(rpy, ratio_rpy, cmap, where)
        if quat is not None:
            _check_agree(quat, quat_rpy, where, sample)
    elif ratio is not None and RATIO_DEG[0] < ratio < RATIO_DEG[1]:
        raise RecordingError(
            f"{where}: the quaternion turns {ratio:.0f}x faster than the gyro integrates (gyro scaled down?)"
        )
    return orientation, quat is not None, notes


def _check_acc(acc: np.ndarray, where: str) -> None:
    """A median |acc| of about 1 is an accelerometer in g."""
    norm = float(np.median(np.linalg.norm(acc, axis=1)))
    if ACC_IN_G[0] < norm < ACC_IN_G[1]:
        raise RecordingError(
            f"{where}: the median |acc| is {norm:.3g}, about 1 g: acc looks like g, convert to m/s^2 (scale 9.80665)"
        )


def _check_step_times(t: np.ndarray, label: str, where: str, sample: Callable[[int], str]) -> list[str]:
    """The control steps' time base: increasing, a median period of 0.5..100 ms; warnings for jitter and gaps."""
    dt = check_time_order(t, where, sample, ".9g")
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
        out.append(jitter_warning(tm, where))
    gaps = np.flatnonzero(dt > GAP_WARN * period)
    if gaps.size:
        i = int(np.argmax(dt))
        out.append(
            f"{where}: {gaps.size} time gap(s) longer than {GAP_WARN:g} median periods, the longest {dt[i]:.3g} s "
            f"at t={t[i]:.9g} s (steps lost?)"
        )
    return out


def jitter_warning(tm: dict[str, Any], where: str) -> str:
    """The warning for a jittered time base (``tm``: :func:`~robot_sysid.recording.recording.timing`)."""
    period = tm["median_dt"]
    return (
        f"{where}: jittered time stamps: {1 / period:.4g} Hz median rate ({period * 1e3:.3g} ms), interval std "
        f"{tm['jitter']:.0%} of the median (above {JITTER_WARN:.0%}: a software-timed loop?)"
    )


def _unit_quaternions(quat: np.ndarray, where: str, sample: Callable[[int], str]) -> tuple[np.ndarray, list[str]]:
    norm = np.linalg.norm(quat, axis=1)
    bad = np.flatnonzero(norm < MIN_QUAT_NORM)
    if bad.size:
        k = int(bad[0])
        raise RecordingError(
            f"{where}: quaternion norm is {norm[k]:.3g} at {sample(k)} ({bad.size} sample(s) under "
            f"{MIN_QUAT_NORM:g}): a zero or unset orientation; expected unit quaternions w, x, y, z"
        )
    far = np.flatnonzero(np.abs(norm - 1.0) > QUAT_NORM_TOL)
    if far.size:
        k = int(far[0])
        raise RecordingError(
            f"{where}: quaternion norm is {norm[k]:.4g} at {sample(k)} ({far.size} sample(s) off 1 by more than "
            f"{QUAT_NORM_TOL:g}; norm {norm.min():.3g}..{norm.max():.3g}): not a unit quaternion w, x, y, z "
            "(components in degrees or scaled?); record unit quaternions, or roll, pitch, yaw in rad instead"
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


def _direction_agreement(t: np.ndarray, quat: np.ndarray, gyro: np.ndarray) -> float | None:
    """Median over moving blocks of RATIO_BLOCK steps of the cosine between the orientation's summed step
    rotations and the summed gyro integral (1: they turn about the same axes); None when fewer than 3 blocks move."""
    travel = step_rotation_vectors(quat)
    expected = 0.5 * (gyro[1:] + gyro[:-1]) * np.diff(t)[:, None]
    nb = travel.shape[0] // RATIO_BLOCK
    a = travel[: nb * RATIO_BLOCK].reshape(nb, RATIO_BLOCK, 3).sum(axis=1)
    b = expected[: nb * RATIO_BLOCK].reshape(nb, RATIO_BLOCK, 3).sum(axis=1)
    na, nb_ = np.linalg.norm(a, axis=1), np.linalg.norm(b, axis=1)
    moving = (na > 0.02) & (nb_ > 0.02)
    if np.count_nonzero(moving) < 3:
        return None
    return float(np.median(np.sum(a[moving] * b[moving], axis=1) / (na[moving] * nb_[moving])))


def _check_quat_order(t: np.ndarray, quat: np.ndarray, gyro: np.ndarray | None, where: str) -> None:
    """Quaternion columns in x, y, z, w order: read as w, x, y, z the orientation turns about other axes than the
    gyro while the reordered one agrees; when nothing moves, read as is it is far from upright and reordered upright."""
    reordered = quat[:, [3, 0, 1, 2]]  # the columns quat_w..quat_z hold x, y, z, w
    as_read = _direction_agreement(t, quat, gyro) if gyro is not None else None
    if as_read is not None:
        other = _direction_agreement(t, reordered, gyro)
        wrong = as_read < ORDER_AGREE[0] and other is not None and other > ORDER_AGREE[1]
        evidence = (
            f"read as w, x, y, z they turn about other axes than the gyro (agreement {as_read:.2f}; "
            f"{other:.2f} as x, y, z, w)"
            if wrong
            else ""
        )
    else:

        def upright(q: np.ndarray) -> float:
            return float(np.mean(1.0 - 2.0 * (q[:, 1] ** 2 + q[:, 2] ** 2) > UPRIGHT_COS))

        up, up_other = upright(quat), upright(reordered)
        wrong = up < 0.5 and up_other > 0.95
        evidence = (
            f"read as w, x, y, z the robot is upright in {up:.0%} of the samples, as x, y, z, w in {up_other:.0%}"
        )
    if wrong:
        raise RecordingError(
            f"{where}: quaternion columns look like x, y, z, w order ({evidence}); map them with --columns "
            "(quat_w: the 4th quaternion column, quat_x..quat_z: the 1st..3rd)"
        )


def _check_signals(val: dict[str, np.ndarray], fields: list[str], cmap: ColumnMap, where: str) -> list[str]:
    """Refuse a recording in which no signal moves (torques, wheel angles and rates, gyro all constant);
    warnings for a torque or gyro group that is zero in every sample."""
    groups = {g: [f for f in fields if (wheel_field(f) or ("",))[0] == g] for g in ("tau_cmd", "q", "qd")}
    groups["gyro"] = [f for f in fields if f in VECTOR_GROUPS["gyro"]]
    zero = {g: all(not np.any(val[f]) for f in fs) for g, fs in groups.items()}
    constant = all(np.all(val[f] == val[f][0]) for fs in groups.values() for f in fs)
    if constant:
        what = "zero" if all(zero.values()) else "constant"
        raise RecordingError(
            f"{where}: every signal is {what} (tau_cmd, q, qd and gyro in all {val['t'].size} samples): nothing was "
            "recorded; check the logger's inputs"
        )
    out = []
    for g, label in (("tau_cmd", "wheel torque commands"), ("gyro", "gyro rates")):
        if zero[g]:
            cols = ", ".join(cmap.describe(f) for f in groups[g])
            out.append(f"{where}: the {label} are zero in every sample ({cols}): not logged?")
    return out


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
    return _block_ratio(step_rotation_vectors(quat), 0.5 * (gyro[1:] + gyro[:-1]) * dt, motion=0.02)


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
