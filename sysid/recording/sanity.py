"""The units sanity layer: magnitudes that cannot come from the declared motor model, named with their cause.

Every reader's recordings pass through :func:`check_samples` (via ``Recording.validate``):
a value no RobStride reply can carry (a velocity beyond full scale, a torque beyond the
limit, an angle that jumps), a time base in the wrong unit or with a hole in it, or
metadata of the wrong type ends in one :class:`~tribology.errors.RecordingError` naming the
column, the sample and the likely cause. What is only suspicious (saturated samples, time
gaps, jitter, a partial recording) comes back as warnings that the reports carry.
All quantities SI: s, rad, rad/s, N m, degC.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping, Sequence
from typing import Any

import numpy as np

from sysid.recording.voltage import check_voltage, input_kind, is_voltage_input, voltage_warnings
from tribology.errors import RecordingError

RAD_PER_DEG = math.pi / 180.0
MIN_SAMPLES = 200  # per recording, for the fit and the diagnosis alike

# Full-scale values of the RobStride feedback fields, per motor model (the u16 scaling table).
MOTOR_LIMITS: dict[str, dict[str, float]] = {
    "rs05": {"qd_range": 50.0, "tau_range": 5.5},
    "rs01": {"qd_range": 44.0, "tau_range": 17.0},
}
DEFAULT_MOTOR_MODEL = "rs05"
# Voltage/duty-driven motors (metadata input: duty|voltage) default to a generic model: no reply field saturates,
# the ranges only bound corrupt readings (qd_range, tau_range in the metadata override them).
DC_MOTOR_MODEL = "dc_motor"
DC_MOTOR_LIMITS = {"qd_range": 1000.0, "tau_range": 100.0}
# Plausible identified values per motor model with a wheel or small load (J [kg m^2], Dc [N m], Dv [N m s/rad]).
PLAUSIBLE_FIT: dict[str, dict[str, tuple[float, float]]] = {
    "rs05": {"J": (5e-5, 5e-2), "Dc": (0.0, 1.0), "Dv": (0.0, 0.05)},
    "rs01": {"J": (5e-5, 0.1), "Dc": (0.0, 3.0), "Dv": (0.0, 0.2)},
}

QD_OVER_FULL_SCALE = 1.05  # a reply cannot exceed full scale; 5 % covers the u16 quantisation and filters
TAU_OVER_LIMIT = 1.5
MAX_ANGLE = 1e6  # rad; larger unwrapped angles lose float precision (and are no motor experiment)
GAP_WARN = 5.0  # sample periods: a longer interval is reported as a time gap
GAP_ERROR_S = 1.0  # s; an interval this long (and GAP_ERROR_PERIODS periods) breaks the time base
GAP_ERROR_PERIODS = 100.0
JITTER_WARN = 0.15  # std / median of the sample interval above which the time base is called jittered
TEMP_RANGE = (-40.0, 200.0)  # degC


def motor_limits(meta: Mapping[str, Any], where: str) -> tuple[str, dict[str, float]]:
    """(motor model, full-scale limits) from the metadata; unknown models need both ranges in the metadata."""
    model = meta.get("motor_model", DC_MOTOR_MODEL if is_voltage_input(meta) else DEFAULT_MOTOR_MODEL)
    if not isinstance(model, str):
        raise RecordingError(f"{where}: metadata motor_model is {model!r}; expected a name such as 'rs05'")
    model = model.lower()
    limits = dict(MOTOR_LIMITS.get(model, DC_MOTOR_LIMITS if model == DC_MOTOR_MODEL else {}))
    for key in ("qd_range", "tau_range"):
        if key in meta:
            value = meta[key]
            if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value) or value <= 0:
                raise RecordingError(f"{where}: metadata {key} is {value!r}; expected a positive number (SI units)")
            limits[key] = float(value)
    if len(limits) < 2:
        raise RecordingError(
            f"{where}: motor_model {model!r} is not a known motor model ({', '.join(sorted(MOTOR_LIMITS))}); "
            "give qd_range [rad/s] and tau_range [N m] in the metadata for another motor"
        )
    return model, limits


def check_samples(
    t: np.ndarray,
    tau_cmd: np.ndarray,
    q: np.ndarray,
    qd: np.ndarray,
    optional: Mapping[str, np.ndarray | None],
    meta: Mapping[str, Any],
    where: str,
    sample: Callable[[int], str],
    min_samples: int = MIN_SAMPLES,
) -> list[str]:
    """Raise RecordingError on data no motor of the declared model produces; return the warnings.

    ``sample(k)`` names sample k in messages (with its file line where the reader knows it).
    """
    columns = {"t": t, "tau_cmd": tau_cmd, "q": q, "qd": qd, **{k: v for k, v in optional.items() if v is not None}}
    lengths = {name: a.size for name, a in columns.items()}
    if len(set(lengths.values())) != 1:
        raise RecordingError(f"{where}: columns have different lengths {lengths}")
    n = t.size
    if n == 0:
        raise RecordingError(f"{where}: no samples")
    for name, a in columns.items():
        bad = np.flatnonzero(~np.isfinite(a))
        if bad.size:
            raise RecordingError(
                f"{where}: column {name} has {bad.size} NaN/inf value(s), first at {sample(int(bad[0]))}"
                + (" (truncated file?)" if bad[0] == n - 1 else "")
            )
    if n < min_samples:
        raise RecordingError(f"{where}: only {n} samples; a fit needs at least {min_samples}")
    model, limits = motor_limits(meta, where)
    warnings = _check_time(t, where, sample)
    if input_kind(meta, where) == "torque":
        _check_torque(columns, model, limits, where, sample)
    else:  # tau_cmd holds volts
        check_voltage(tau_cmd, meta, where, sample)
        _check_torque({k: v for k, v in columns.items() if k != "tau_cmd"}, model, limits, where, sample)
    _check_velocity(qd, model, limits, where, sample)
    big = np.flatnonzero(np.abs(q) > MAX_ANGLE)
    if big.size:
        k = int(big[0])
        raise RecordingError(f"{where}: |q| is {abs(q[k]):g} rad at {sample(k)}: a corrupt reading")
    _check_radians(t, q, qd, where)  # degrees first: they also make q "jump"
    if input_kind(meta, where) == "servo":
        check_servo_units(t, q, qd, optional.get("goal_position"), optional.get("torque_enable"), meta, where)
    _check_angle(t, q, qd, limits, where, sample)
    temp = columns.get("temp_c")
    if temp is not None:
        out = np.flatnonzero((temp < TEMP_RANGE[0]) | (temp > TEMP_RANGE[1]))
        if out.size:
            k = int(out[0])
            raise RecordingError(
                f"{where}: temp_c is {temp[k]:g} at {sample(k)}, outside {TEMP_RANGE[0]:g}..{TEMP_RANGE[1]:g} degC "
                "(is it in K or degF?)"
            )
    if is_voltage_input(meta):
        warnings += voltage_warnings(tau_cmd, meta, where)
        columns = {k: v for k, v in columns.items() if k != "tau_cmd"}
    warnings += _saturation(columns, limits, where)
    return warnings


def check_time_order(t: np.ndarray, where: str, sample: Callable[[int], str], precision: str = ".6g") -> np.ndarray:
    """The intervals ``np.diff(t)`` [s] of strictly increasing times ``t`` [s]; a time that goes backwards or
    repeats is a RecordingError naming its sample (``sample(k)``; times formatted with ``precision``)."""
    dt = np.diff(t)
    back = np.flatnonzero(dt < 0)
    if back.size:
        i = int(back[0]) + 1
        raise RecordingError(
            f"{where}: time goes backwards at {sample(i)} (t={t[i]:{precision}} s after {t[i - 1]:{precision}} s)"
        )
    dup = np.flatnonzero(dt == 0)
    if dup.size:
        i = int(dup[0]) + 1
        raise RecordingError(f"{where}: duplicate time at {sample(i)} (t={t[i]:{precision}} s)")
    return dt


def _check_time(t: np.ndarray, where: str, sample: Callable[[int], str]) -> list[str]:
    """The motor recording's time base: seconds at 10 Hz..10 kHz without holes; warnings for gaps and jitter."""
    dt = check_time_order(t, where, sample)
    period = float(np.median(dt))
    if period > 0.1:
        raise RecordingError(
            f"{where}: median sample period is {period:g}; expected seconds at 10 Hz..10 kHz (is t in ms?)"
        )
    if period < 1e-4:
        raise RecordingError(
            f"{where}: median sample period is {period:g} s; expected 10 Hz..10 kHz (is t in a wrong unit?)"
        )
    holes = time_holes(t)
    if holes.size:  # the loader splits recordings at holes (split_at_holes); a Recording built in code may not
        i = int(holes[0])
        raise RecordingError(
            f"{where}: time jumps by {dt[i - 1]:.6g} s at {sample(i)} (t={t[i - 1]:.6g} -> {t[i]:.6g} s, "
            f"median period {period:.3g} s): a corrupt time stamp or a pause; split the recording there"
        )
    warnings = []
    gaps = np.flatnonzero(dt > GAP_WARN * period)
    if gaps.size:
        warnings.append(
            f"{where}: {gaps.size} time gap(s) longer than {GAP_WARN:g} sample periods, the longest "
            f"{dt.max():.3g} s at t={t[int(np.argmax(dt))]:.6g} s (samples lost?)"
        )
    jitter = float(np.std(dt) / period)
    if jitter > JITTER_WARN:
        warnings.append(
            f"{where}: jittered time stamps: sample period {period * 1e3:.3g} ms median, "
            f"{np.std(dt) * 1e3:.3g} ms std, {np.percentile(dt, 99) * 1e3:.3g} ms p99 (a software-timed loop?)"
        )
    return warnings


def time_holes(t: np.ndarray) -> np.ndarray:
    """Indices k where the interval t[k] - t[k-1] is longer than 1 s and 100 median periods (a pause, a lost
    connection or a corrupt time stamp): the dynamics cannot be integrated across them."""
    if t.size < 2 or not np.all(np.isfinite(t)):
        return np.zeros(0, dtype=int)  # validate() names the non-finite sample
    dt = np.diff(t)
    if not np.all(np.isfinite(dt)):
        return np.zeros(0, dtype=int)
    period = float(np.median(dt))
    return np.flatnonzero(dt > max(GAP_ERROR_S, GAP_ERROR_PERIODS * period)) + 1


def _check_torque(columns, model: str, limits: Mapping[str, float], where: str, sample) -> None:
    for name in ("tau_cmd", "tau_meas"):
        a = columns.get(name)
        if a is None:
            continue
        k = int(np.argmax(np.abs(a)))
        if abs(a[k]) > TAU_OVER_LIMIT * limits["tau_range"]:
            raise RecordingError(
                f"{where}: |{name}| reaches {abs(a[k]):g} at {sample(k)}, beyond the {model} limit "
                f"{limits['tau_range']:g} N m (is torque in mN m?)"
            )


def _check_velocity(qd: np.ndarray, model: str, limits: Mapping[str, float], where: str, sample) -> None:
    full = limits["qd_range"]
    over = np.flatnonzero(np.abs(qd) > QD_OVER_FULL_SCALE * full)
    if not over.size:
        return
    k = int(over[0])
    peak = float(np.max(np.abs(qd)))
    if over.size <= max(3, qd.size // 1000):
        cause = f"{over.size} isolated sample(s): a corrupt reading"
    else:
        cause = "qd in deg/s? convert to rad/s (a motor faster than this model: set qd_range in the metadata)"
    raise RecordingError(
        f"{where}: |qd| is {abs(qd[k]):g} rad/s at {sample(k)} (peak {peak:g}), beyond the {model} full scale "
        f"{full:g} rad/s that a reply can carry: {cause}"
    )


def _check_angle(t: np.ndarray, q: np.ndarray, qd: np.ndarray, limits: Mapping[str, float], where: str, sample) -> None:
    step = np.abs(np.diff(q))
    allowed = 2.0 * limits["qd_range"] * np.diff(t) + 0.05
    saturated = np.abs(qd) >= 0.995 * limits["qd_range"]  # the reply clamps qd, not q: q may outrun it there
    along = np.sign(np.diff(q)) == np.sign(qd[1:])  # ... in the direction qd reports (a wrap goes back)
    jumps = np.flatnonzero((step > allowed) & ~((saturated[1:] | saturated[:-1]) & along))
    if jumps.size:
        i = int(jumps[0]) + 1
        raise RecordingError(
            f"{where}: q jumps by {step[i - 1]:.4g} rad at {sample(i)}, more than the full-scale velocity allows "
            f"({allowed[i - 1]:.3g} rad): a corrupt reading, or a wrapped angle (q must be unwrapped)"
        )


def travel_ratio(t: np.ndarray, q: np.ndarray, qd: np.ndarray, block: int = 50) -> float | None:
    """Median over blocks of ``block`` samples of the angle travelled by ``q`` over ``qd``'s integral (1 when
    both are in the same unit); None with under three blocks of clear motion (0.05 in either unit)."""
    dt = np.diff(t)
    travelled = np.abs(np.diff(q))
    expected = 0.5 * np.abs(qd[1:] + qd[:-1]) * dt
    n = travelled.size // block
    if n == 0:
        return None
    trav = travelled[: n * block].reshape(n, block).sum(axis=1)
    expc = expected[: n * block].reshape(n, block).sum(axis=1)
    moving = (expc > 0.05) & (trav > 0.05)  # blocks where both show a clear motion (0.05 rad or deg)
    if np.count_nonzero(moving) < 3:
        return None
    return float(np.median(trav[moving] / np.maximum(expc[moving], 1e-12)))


def _check_radians(t: np.ndarray, q: np.ndarray, qd: np.ndarray, where: str, block: int = 50) -> None:
    """Compare the angle travelled with qd's integral, block by block: a median ratio of 57.3 means degrees.

    The median over blocks of ``block`` samples with motion is not moved by a few corrupt samples
    (the jump check names those).
    """
    ratio = travel_ratio(t, q, qd, block)
    if ratio is None:
        return  # too little motion to tell
    if 40.0 < ratio < 80.0:
        raise RecordingError(
            f"{where}: q changes {ratio:.0f}x faster than the integral of qd; q looks like degrees, convert to rad"
        )
    if 1 / 80.0 < ratio < 1 / 40.0:
        raise RecordingError(
            f"{where}: q changes {1 / ratio:.0f}x slower than the integral of qd; qd looks like deg/s, convert to rad/s"
        )


RPM_PER_RAD_S = 60.0 / (2.0 * math.pi)  # 9.55: a speed in rpm is this many times its value in rad/s
DEG_PER_RPM_S = 6.0  # an angle in deg travels 6x the integral of its speed in rpm (360 deg/rev / 60 s/min)
GOAL_OVER_POSITIONS = 20.0  # goal span / position span beyond which (and beyond a turn) the goals are not rad
TURN = 2.0 * math.pi


def _near(ratio: float, value: float, tol: float = 0.25) -> bool:
    """True when ``ratio`` is within ``tol`` (relative, in log terms) of ``value``."""
    return abs(math.log(ratio / value)) < math.log1p(tol)


def check_servo_units(
    t: np.ndarray,
    q: np.ndarray,
    qd: np.ndarray,
    goal: np.ndarray | None,
    enable: np.ndarray | None,
    meta: Mapping[str, Any],
    where: str,
) -> None:
    """Servo logs: the speed against the positions' derivative (rpm), the goals' span against the positions'
    (goals in degrees) and a pendulum's swing (positions in degrees); one-line RecordingError naming the column
    and the likely unit. Angles [rad], speeds [rad/s]."""
    from sysid.recording.servo import rig_from_meta

    ratio = travel_ratio(t, q, qd)  # q's travel over qd's integral: 1 in rad and rad/s
    if ratio is not None and _near(ratio, 1.0 / RPM_PER_RAD_S):
        raise RecordingError(
            f"{where}: speed (qd) is {1 / ratio:.3g}x the derivative of the positions: speed looks like rpm, "
            "convert to rad/s (x 2 pi / 60)"
        )
    if ratio is not None and _near(ratio, DEG_PER_RPM_S):
        raise RecordingError(
            f"{where}: the positions change {ratio:.3g}x faster than the integral of the speed: positions in "
            "degrees with speed in rpm? convert to rad and rad/s"
        )
    on = enable > 0.5 if enable is not None else np.ones(q.size, bool)
    q_span = float(np.ptp(q[on])) if on.any() else 0.0
    if goal is not None and on.any():
        goal_span = float(np.ptp(goal[on]))
        if goal_span > TURN and goal_span > GOAL_OVER_POSITIONS * max(q_span, 1e-3):
            raise RecordingError(
                f"{where}: goal_position spans {goal_span:.4g} while the positions span {q_span:.3g} rad "
                f"({goal_span / max(q_span, 1e-3):.0f}x): goal_position looks like degrees, convert to rad"
            )
    swing = float(np.ptp(q))
    if rig_from_meta(meta, where).kind == "pendulum" and swing > TURN:
        raise RecordingError(
            f"{where}: position (q) swings {swing:.4g} rad on a pendulum, more than a turn (2 pi): positions look "
            "like degrees, convert to rad"
        )


def validate_all(recordings: Sequence[Any], note: Callable[[str], None] | None, min_samples: int = MIN_SAMPLES) -> None:
    """Run the units sanity layer (``Recording.validate``) on every recording before any fit or diagnosis; each
    warning goes to ``note``. RecordingError (one line) for the first recording that fails."""
    for rec in recordings:
        for message in rec.validate(min_samples=min_samples):
            if note:
                note(message)


def _saturation(columns, limits: Mapping[str, float], where: str) -> list[str]:
    warnings = []
    sat_qd = int(np.count_nonzero(np.abs(columns["qd"]) >= 0.995 * limits["qd_range"]))
    if sat_qd:
        warnings.append(
            f"{where}: {sat_qd} velocity sample(s) at the {limits['qd_range']:g} rad/s full scale "
            "(saturated); they are left out of the fit"
        )
    for name in ("tau_cmd", "tau_meas"):
        a = columns.get(name)
        if a is not None:
            sat = int(np.count_nonzero(np.abs(a) >= 0.995 * limits["tau_range"]))
            if sat:
                warnings.append(f"{where}: {sat} {name} sample(s) at the {limits['tau_range']:g} N m limit (saturated)")
    return warnings


def recording_warnings(meta: Mapping[str, Any], where: str, pieces: Mapping[str, Any] | None = None) -> list[str]:
    """Warnings about how the recording was made and read: split at time holes (``pieces``, from the
    loader), truncated file, no clean close, an aborted run."""
    out = []
    enc = meta.get("encoder")
    if isinstance(enc, Mapping) and "window_s" in enc:  # velocity derived from counts (sysid.recording.encoder)
        out.append(
            f"{where}: velocity derived from encoder counts ({enc['rad_per_count']:.4g} rad/count, local quadratic "
            f"fit over {enc['window_s'] * 1e3:.3g} ms: a smoothed velocity, coloured residuals); sample period "
            f"{enc['period_median_s'] * 1e3:.3g} ms median, jitter std {enc['jitter_std']:.1%}, "
            f"max {enc['jitter_max']:.1%} of the median"
        )
    if pieces and pieces.get("piece") == 1:  # once per split recording
        out.append(
            f"{where}: split at {len(pieces['holes_s'])} time hole(s) "
            f"({', '.join(f'{h:.3g} s' for h in pieces['holes_s'][:5])}) into {pieces['of']} piece(s) fitted "
            f"jointly; {pieces['dropped']} piece(s) under {MIN_SAMPLES} samples left out"
        )
    if meta.get("truncated"):
        out.append(f"{where}: truncated recording ({meta.get('truncated_reason') or 'cut off'}); the end is missing")
    if "events" in meta:  # an MCAP written by ballbot log
        end = meta.get("run_end")
        if not isinstance(end, dict):
            out.append(f"{where}: no run_end record: the logging run did not close cleanly (killed?)")
        else:
            reason = str(end.get("reason", "completed"))
            if reason != "completed":
                detail = str(end.get("message", "")).strip()
                out.append(f"{where}: the logging run ended {reason!r}" + (f": {detail}" if detail else ""))
    return out


def fit_warnings(values: Mapping[str, float], model: str, motor: str) -> list[str]:
    """Warnings for identified values far outside what the motor model plausibly gives."""
    ranges = PLAUSIBLE_FIT.get(model)
    if not ranges:
        return []
    out = []
    for name, (lo, hi) in ranges.items():
        v = values.get(name)
        if v is not None and not lo <= v <= hi:
            out.append(
                f"motor {motor}: fitted {name} = {v:.4g} is outside the plausible {lo:g}..{hi:g} for a {model} "
                "(check the units of the recording and the motor model)"
            )
    return out
