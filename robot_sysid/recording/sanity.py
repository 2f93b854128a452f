"""What is off in a robot log that reads fine: the sanity warnings a diagnosis reports before it trusts the data.

:func:`robot_log_warnings` gives one line per finding: constant or all-zero columns, saturated wheel
commands (the share of samples at the model's torque limit), falls and aborts (tilt past a limit),
orientation jumps (an IMU re-zero), stretches where the robot is held still, a gyro that disagrees with
the derivative of the orientation, a jittered time base, and a gyro that was not measured (derived or a
constant). :func:`excluded_spans` gives the time spans a diagnosis leaves out of its restarts (falls,
jumps, held-still stretches). Pure numpy; the torque limits come from the model (passed in). SI units,
radians.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np
from scipy.ndimage import maximum_filter1d, minimum_filter1d

from model_gen.rotations import step_rotation_vectors
from robot_sysid.recording.checks import jitter_warning
from robot_sysid.recording.columns import VECTOR_GROUPS
from robot_sysid.recording.derive import body_rates, centred_average, smooth_samples
from robot_sysid.recording.recording import RobotRecording, columns_of

__all__ = [
    "TILT_LIMIT",
    "excluded_spans",
    "fall_spans",
    "gyro_disagreement",
    "orientation_jumps",
    "robot_log_warnings",
    "saturation_shares",
    "still_spans",
]

TILT_LIMIT = math.radians(20.0)  # rad: a balancing robot tilted further has fallen (or is falling)
FALL_PAD_S = 0.5  # s before and after a fall, and around a jump, left out too
SATURATION_WARN = 0.05  # share of a wheel's samples at its torque limit above which the commands are saturated
SATURATION_TOL = 1e-3  # |tau| >= (1 - tol) * limit counts as at the limit
JUMP_RAD = math.radians(10.0)  # rad turned in one sample: beyond any balancing motion (17 rad/s at 100 Hz)
JUMP_GYRO_FACTOR = 5.0  # ... and this many times what the measured gyro integrates over that sample
STILL_S = 1.0  # s: the shortest held-still stretch reported
STILL_WHEEL = 2e-3  # rad: no wheel turns by more over a held-still stretch
STILL_TILT = math.radians(0.5)  # rad: nor does the tilt change by more
GYRO_SIGNAL = 0.02  # rad/s: rms orientation rate about an axis under which the gyro is not compared
GYRO_SMOOTH_S = 0.2  # s, centred average of both rates before they are compared (the derivative's noise)
GYRO_MIN_CORR = 0.3  # correlation of the smoothed gyro with the orientation's rate below which they disagree
GYRO_RATIO = (0.5, 2.0)  # rms(gyro) / rms(orientation rate) outside this: a wrong scale
COMMAND_COLUMNS = ("cmd_vx", "cmd_vy", "cmd_wz")  # velocity commands: zero throughout is a valid script


def _where(rec: RobotRecording) -> str:
    return rec.source or "the recording"


def _column_name(rec: RobotRecording, field: str) -> str:
    """How a message names a field: ``column enc2 (field q_0)`` when a column map renamed it, else ``column q_0``."""
    spec = (rec.meta.get("column_map") or {}).get("fields", {}).get(field)
    col = spec.get("column") if isinstance(spec, dict) else None
    return f"column {col} (field {field})" if col and col != field else f"column {field}"


def tilt_angles(rec: RobotRecording) -> np.ndarray:
    """(n,) angle [rad] between the IMU frame's z axis and the vertical."""
    q = rec.quat
    return np.arccos(np.clip(1.0 - 2.0 * (q[:, 1] ** 2 + q[:, 2] ** 2), -1.0, 1.0))


def _runs(mask: np.ndarray) -> list[tuple[int, int]]:
    """Index ranges [i0, i1) where ``mask`` is true."""
    d = np.diff(np.concatenate([[0], mask.astype(np.int8), [0]]))
    return list(zip(np.flatnonzero(d == 1).tolist(), np.flatnonzero(d == -1).tolist(), strict=True))


def _merge(spans: list[tuple[float, float]]) -> list[tuple[float, float]]:
    out: list[list[float]] = []
    for a, b in sorted(spans):
        if out and a <= out[-1][1]:
            out[-1][1] = max(out[-1][1], b)
        else:
            out.append([a, b])
    return [(a, b) for a, b in out]


def fall_spans(rec: RobotRecording, tilt_limit: float = TILT_LIMIT) -> list[tuple[float, float]]:
    """Time spans [s] where the robot has fallen or is falling: tilt past ``tilt_limit`` [rad], from
    FALL_PAD_S before the limit is crossed to FALL_PAD_S after the robot is back within it (clipped to the log)."""
    t = rec.t
    spans = [
        (max(t[0], t[i0] - FALL_PAD_S), min(t[-1], t[i1 - 1] + FALL_PAD_S))
        for i0, i1 in _runs(tilt_angles(rec) > tilt_limit)
    ]
    return _merge(spans)


def orientation_jumps(rec: RobotRecording) -> list[tuple[float, float]]:
    """(time [s], angle [rad]) of each sample where the orientation turns by more than JUMP_RAD from the previous
    one (and, when the gyro was measured, by more than JUMP_GYRO_FACTOR times its integral): an IMU re-zero."""
    angle = np.linalg.norm(step_rotation_vectors(rec.quat), axis=1)
    big = angle > JUMP_RAD
    if not any(f in rec.derived for f in VECTOR_GROUPS["gyro"]):
        turned = np.linalg.norm(0.5 * (rec.gyro[1:] + rec.gyro[:-1]), axis=1) * np.diff(rec.t)
        big &= angle > JUMP_GYRO_FACTOR * turned
    return [(float(rec.t[i + 1]), float(angle[i])) for i in np.flatnonzero(big)]


def still_spans(rec: RobotRecording, min_s: float = STILL_S) -> list[tuple[float, float]]:
    """Time spans [s] covered by windows of ``min_s`` in which the robot is held still: no wheel turns by more than
    STILL_WHEEL and the tilt changes by less than STILL_TILT (a balancing robot always moves its wheels a little)."""
    t = rec.t
    L = int(math.ceil(min_s / rec.timing["median_dt"])) + 1 if rec.n > 1 else 0
    if L < 2 or rec.n < L:
        return []
    q_range = _window_ranges(rec.q, L).max(axis=1)
    tilt_range = _window_ranges(tilt_angles(rec), L)
    still = (q_range <= STILL_WHEEL) & (tilt_range < STILL_TILT) & (t[L - 1 :] - t[: rec.n - L + 1] >= min_s - 1e-9)
    covered = np.zeros(rec.n + 1, dtype=int)
    starts = np.flatnonzero(still)
    np.add.at(covered, starts, 1)
    np.add.at(covered, starts + L, -1)
    mask = np.cumsum(covered)[: rec.n] > 0
    return [(float(t[i0]), float(t[i1 - 1])) for i0, i1 in _runs(mask)]


def _window_ranges(x: np.ndarray, L: int) -> np.ndarray:
    """max - min of ``x`` (n, ...) over each window of ``L`` samples starting at 0 .. n - L, along axis 0 (O(n))."""
    mx = maximum_filter1d(x, size=L, axis=0, mode="nearest")
    mn = minimum_filter1d(x, size=L, axis=0, mode="nearest")
    c = np.arange(x.shape[0] - L + 1) + L // 2  # the centre scipy gives the window [i, i + L)
    return mx[c] - mn[c]


def saturation_shares(rec: RobotRecording, torque_limits: Sequence[float] | float) -> np.ndarray:
    """(W,) share of each wheel's samples whose |tau_cmd| is at (or beyond) its torque limit [N m]."""
    lim = np.broadcast_to(np.asarray(torque_limits, dtype=float), (rec.n_wheels,))
    return np.mean(np.abs(rec.tau_cmd) >= (1.0 - SATURATION_TOL) * lim[None, :], axis=0)


def gyro_disagreement(rec: RobotRecording) -> list[tuple[str, str]]:
    """(gyro field, why) for each measured gyro axis that disagrees with the derivative of the orientation (both
    smoothed alike: the derivative's 0.04 s, then GYRO_SMOOTH_S; the samples around orientation jumps left out):
    constant while the orientation turns about it, a correlation under GYRO_MIN_CORR (wrong axis or sign), or
    an rms ratio outside GYRO_RATIO (wrong scale). Axes the orientation turns about by less than GYRO_SIGNAL
    rms are not compared."""
    width = smooth_samples(rec.t)
    slow = smooth_samples(rec.t, GYRO_SMOOTH_S)
    d = centred_average(body_rates(rec.t, rec.quat), slow)
    g = centred_average(centred_average(rec.gyro, width), slow)
    keep = np.ones(rec.n, dtype=bool)  # the derivative across a jump is a spike: left out with its smoothing
    for t_jump, _ in orientation_jumps(rec):
        i = int(np.searchsorted(rec.t, t_jump))
        keep[max(0, i - width - slow) : i + width + slow] = False
    d, g = d[keep], g[keep]
    out = []
    for k, name in enumerate(VECTOR_GROUPS["gyro"]):
        if (name in rec.derived and not rec.derived[name].startswith("constant")) or d.shape[0] < 2:
            continue
        dk, gk = d[:, k] - d[:, k].mean(), g[:, k] - g[:, k].mean()
        rms_d, rms_g = float(np.sqrt(np.mean(dk**2))), float(np.sqrt(np.mean(gk**2)))
        if rms_d < GYRO_SIGNAL:
            continue
        if rms_g == 0.0:
            out.append((name, f"constant while the orientation turns about that axis at {rms_d:.3g} rad/s rms"))
            continue
        corr = float(np.mean(dk * gk) / (rms_d * rms_g))
        ratio = rms_g / rms_d
        if corr < GYRO_MIN_CORR:
            hint = " (a reversed axis?)" if corr < -GYRO_MIN_CORR else " (another axis, or not this IMU's rate?)"
            out.append((name, f"correlation {corr:.2f} with the orientation's rate about that axis{hint}"))
        elif not GYRO_RATIO[0] < ratio < GYRO_RATIO[1]:
            out.append((name, f"{ratio:.2f}x the orientation's rate about that axis (rms; a wrong scale or unit?)"))
    return out


def excluded_spans(rec: RobotRecording, tilt_limit: float = TILT_LIMIT) -> list[tuple[float, float]]:
    """The time spans [s] a diagnosis leaves out of its restarts, merged and sorted: falls and aborts
    (:func:`fall_spans`), FALL_PAD_S around each orientation jump, and the held-still stretches."""
    t0, t1 = float(rec.t[0]), float(rec.t[-1])
    jumps = [(max(t0, t - FALL_PAD_S), min(t1, t + FALL_PAD_S)) for t, _ in orientation_jumps(rec)]
    return _merge(fall_spans(rec, tilt_limit) + jumps + still_spans(rec))


def robot_log_warnings(
    rec: RobotRecording, torque_limits: Sequence[float] | float | None = None, tilt_limit: float = TILT_LIMIT
) -> list[str]:
    """One line per thing that is off in ``rec`` (each starting with its source). ``torque_limits``: the model's
    wheel command bounds [N m; duty for a duty-driven wheel] (one, or one per wheel), None to skip the saturation
    check; ``tilt_limit`` [rad]:
    past it the robot has fallen. The reader's own warnings (``rec.warnings``) are not repeated."""
    where = _where(rec)
    out = _not_measured(rec, where) + _constant_columns(rec, where)
    if torque_limits is not None:
        for k, share in enumerate(saturation_shares(rec, torque_limits)):
            if share > SATURATION_WARN:
                lim = np.broadcast_to(np.asarray(torque_limits, dtype=float), (rec.n_wheels,))[k]
                out.append(
                    f"{where}: saturated commands: {_column_name(rec, f'tau_cmd_{k}')} is at the model's wheel "
                    f"command limit {lim:.4g} (N m, or duty for a duty-driven wheel) in {share:.0%} of the samples; "
                    "what the wheel delivers there depends on the driver and, for a DC motor, its back-EMF at speed"
                )
    falls = fall_spans(rec, tilt_limit)
    if falls:
        total = sum(b - a for a, b in falls)
        first = ", ".join(f"{a:.2f}..{b:.2f} s" for a, b in falls[:3]) + (", ..." if len(falls) > 3 else "")
        out.append(
            f"{where}: {len(falls)} fall(s) or abort(s): tilt past {math.degrees(tilt_limit):.0f} deg ({first}; "
            f"{total:.3g} s in all, padded by {FALL_PAD_S:g} s); these spans are left out of the restarts"
        )
    jumps = orientation_jumps(rec)
    if jumps:
        t, a = max(jumps, key=lambda j: j[1])
        out.append(
            f"{where}: the orientation jumps in one sample {len(jumps)} time(s), the largest by {math.degrees(a):.0f} "
            f"deg at t={t:.3f} s: an IMU re-zero or reset; {FALL_PAD_S:g} s around each jump is left out"
        )
    still = still_spans(rec)
    if still:
        total = sum(b - a for a, b in still)
        a, b = max(still, key=lambda s: s[1] - s[0])
        out.append(
            f"{where}: held still for {total:.3g} s in {len(still)} stretch(es) (the longest {a:.2f}..{b:.2f} s): no "
            f"wheel turns by {STILL_WHEEL * 1e3:g} mrad, the tilt changes under {math.degrees(STILL_TILT):g} deg; a "
            "balancing robot always moves: held, or on a stand; left out of the restarts"
        )
    for name, why in gyro_disagreement(rec):
        col = _column_name(rec, name)
        out.append(f"{where}: the gyro disagrees with the derivative of the orientation: {col} {why}")
    tm = rec.timing
    if tm["jittered"] and not any("jittered time stamps" in w for w in rec.warnings):
        out.append(jitter_warning(tm, where))
    return out


def _not_measured(rec: RobotRecording, where: str) -> list[str]:
    """A line for the gyro fields the log did not record (derived from the orientation, or a constant), one for the
    other fields it did not record (a wheel rate derived from its angle, a constant)."""
    out = []
    gyro = [f for f in VECTOR_GROUPS["gyro"] if f in rec.derived]
    if gyro:
        hows = {f: rec.derived[f] for f in gyro}
        parts = [f"{', '.join(f for f in gyro if hows[f] == h)}: {h}" for h in dict.fromkeys(hows.values())]
        const = any(h.startswith("constant") for h in hows.values())
        out.append(
            f"{where}: no gyro in the log ({'; '.join(parts)}): the gyro signal group "
            + ("carries nothing for a constant and " if const else "")
            + "repeats the orientation, no evidence of its own"
        )
    others = [f for f in rec.derived if f not in gyro]
    if others:
        out.append(
            f"{where}: not measured: "
            + "; ".join(f"{f}: {rec.derived[f]}" for f in others)
            + " (a derived wheel rate repeats its angle; a constant carries nothing)"
        )
    return out


def _constant_columns(rec: RobotRecording, where: str) -> list[str]:
    """A line per recorded column (not t, not arm joints, not velocity commands, not a field the map set) that never
    changes."""
    out = []
    for name, a in columns_of(rec).items():
        if name == "t" or name.startswith("arm_") or name in COMMAND_COLUMNS or name in rec.derived or a.size < 2:
            continue
        if np.all(a == a[0]):
            what = "zero in every sample" if a[0] == 0 else f"constant {a[0]:.6g} in every sample"
            out.append(f"{where}: {_column_name(rec, name)} is {what}: not logged, or a stuck sensor?")
    return out
