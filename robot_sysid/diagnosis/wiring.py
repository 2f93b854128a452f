"""The wiring check: which logged motor is which model wheel, and with which sign, before any fit.

A log whose wheel columns are in another order than the model's wheels, or whose motor or encoder
turns the other way, is not missing physics: the model's response to the commanded torques lands on
the wrong wheels. :func:`wiring_check` tries mappings of the logged wheels onto the model's (first
each motor's torque sign against its own encoder, by the wheel rates; then the 3! orders x 2^3
mounting signs, applied alike to tau_cmd, q and qd; then, from the best, the torque signs and the
encoder signs apart) and scores how well the model predicts the recording under it:
the restarts of :mod:`robot_sysid.diagnosis.predict` over a short horizon (0.1 s), the tilt, yaw,
gyro and wheel-rate errors. A mapping other than the recorded one that predicts clearly better is
reported, with the ``--columns`` map that reads the log that way. SI units, radians.
"""

from __future__ import annotations

import itertools
from collections.abc import Sequence
from dataclasses import dataclass, replace
from typing import Any

import mujoco
import numpy as np

from robot_sysid.diagnosis.predict import CommandSensorPath, RestModel, Windows, make_windows, predict
from robot_sysid.recording import RobotRecording
from robot_sysid.recording.sanity import excluded_spans

HORIZON_S = 0.1  # s: short enough that the closed loop has not yet corrected a wrong response
STRIDE_S = 0.25  # s between the restarts the check uses
MAX_RESTARTS = 20  # evenly spread over the log: the check's cost is (candidates x restarts) short rollouts
CLEAR_GAIN = 1.5  # the recorded mapping's score over the best other's above this: the wiring contradicts the model
SIGNALS = ("tilt", "yaw", "gyro", "wheel_rate")
WHEEL_FIELDS = ("tau_cmd", "q", "qd", "tau_meas")
MAX_WHEELS = 4  # n! x 2^n mappings: 384 for 4 wheels; more are not checked


@dataclass(frozen=True)
class WheelMapping:
    """Model wheel k reads logged wheel ``order[k]``: its torque times ``torque_sign[k]``, its angle and rate
    times ``state_sign[k]``."""

    order: tuple[int, ...]
    torque_sign: tuple[int, ...]
    state_sign: tuple[int, ...]

    @classmethod
    def identity(cls, n: int) -> WheelMapping:
        return cls(tuple(range(n)), (1,) * n, (1,) * n)

    @property
    def is_identity(self) -> bool:
        return self == WheelMapping.identity(len(self.order))

    def apply(self, rec: RobotRecording) -> RobotRecording:
        """``rec`` with its wheel columns read through this mapping."""
        p, st, ss = list(self.order), np.asarray(self.torque_sign, float), np.asarray(self.state_sign, float)
        out = replace(rec, meta=dict(rec.meta), warnings=list(rec.warnings), derived=dict(rec.derived))
        out.tau_cmd = rec.tau_cmd[:, p] * st
        out.q = rec.q[:, p] * ss
        out.qd = rec.qd[:, p] * ss
        if rec.tau_meas is not None:
            out.tau_meas = rec.tau_meas[:, p] * st
        return out

    def inverse(self) -> WheelMapping:
        """The mapping that undoes this one: ``c.inverse().apply(c.apply(rec))`` is ``rec``."""
        inv = tuple(int(i) for i in np.argsort(self.order))
        return WheelMapping(inv, tuple(self.torque_sign[j] for j in inv), tuple(self.state_sign[j] for j in inv))

    def to_json(self) -> dict[str, list[int]]:
        return {"order": list(self.order), "torque_sign": list(self.torque_sign), "state_sign": list(self.state_sign)}

    def describe(self) -> str:
        """``model wheel 0 <- logged wheel 1 (torque -1, encoder -1), ...`` for the wheels that change."""
        parts = []
        for k, (j, a, b) in enumerate(zip(self.order, self.torque_sign, self.state_sign, strict=True)):
            if (j, a, b) != (k, 1, 1):
                signs = f"sign {a:+d}" if a == b else f"torque sign {a:+d}, encoder sign {b:+d}"
                parts.append(f"model wheel {k} <- logged wheel {j} ({signs})")
        return "; ".join(parts) or "as recorded"


def wiring_check(
    rec: RobotRecording,
    m: mujoco.MjModel,
    path: CommandSensorPath | None = None,
    horizon_s: float = HORIZON_S,
    max_restarts: int = MAX_RESTARTS,
    rm: RestModel | None = None,
) -> dict[str, Any]:
    """Score the wheel mappings of ``rec`` onto the model ``m`` (delay-free; ``path``: its command path, e.g. the
    latency) over short restarts, and say whether the recorded one is the one that fits.

    Returns ``consistent`` (bool), ``best`` and ``as_recorded`` (mapping and ``score``: the mean over the signal
    groups of the squared prediction error over the recorded mapping's; 1 as recorded), ``runner_up`` (the best
    mapping other than ``best``), ``gain`` (as recorded over best), ``per_wheel`` (each model wheel's rms
    wheel-rate error [rad/s] as recorded and under ``best``), ``restarts``, ``horizon_s``, ``candidates``,
    ``message`` (one line) and ``suggested_columns`` (a ``--columns`` map reading the log the best way; None
    when consistent)."""
    path = path or CommandSensorPath()
    rm = rm or RestModel.build(m)
    n = rec.n_wheels
    windows = _windows(rec, horizon_s, max_restarts)
    if windows.start.size < 3 or n > MAX_WHEELS:
        return _untestable(rec, n, windows, horizon_s)
    errors: dict[WheelMapping, dict[str, float]] = {}
    wheel_rms: dict[WheelMapping, list[float]] = {}  # per model wheel: the rms wheel-rate error [rad/s]
    cached = set(rm.restarts)
    alive = []  # the mapped recordings stay alive: the restart cache is keyed by the recording's id

    def score(c: WheelMapping, signals: Sequence[str] = SIGNALS) -> float:
        if c not in errors:
            alive.append(c.apply(rec))
            p = predict(rm, [rm.m], [path], alive[-1], windows)[0]
            errors[c] = {s: float(np.mean(p.residual[s] ** 2)) for s in SIGNALS if s in p.residual}
            wheel_rms[c] = np.sqrt(np.mean(p.residual["wheel_rate"] ** 2, axis=(0, 1))).tolist()
        ref = errors.get(WheelMapping.identity(n)) or errors[c]
        return float(np.mean([errors[c][s] / max(ref[s], 1e-300) for s in signals if s in ref]))

    ident = WheelMapping.identity(n)
    score(ident)
    # each logged motor's torque sign against its own encoder (a wheel's torque turns that wheel first, whatever its
    # place), by the wheel rates alone
    rel = min(
        (WheelMapping(ident.order, signs, ident.state_sign) for signs in itertools.product((1, -1), repeat=n)),
        key=lambda c: score(c, ("wheel_rate",)),
    ).torque_sign
    for order in itertools.permutations(range(n)):  # then the motors' places and mounting signs
        for signs in itertools.product((1, -1), repeat=n):
            score(WheelMapping(order, tuple(signs[k] * rel[j] for k, j in enumerate(order)), signs))
    best = min(errors, key=score)
    for _ in range(2):  # the torque signs and the encoder signs apart, from the best joint mapping
        start = best
        for signs in itertools.product((1, -1), repeat=n):
            score(WheelMapping(best.order, signs, best.state_sign))
        best = min(errors, key=score)
        for signs in itertools.product((1, -1), repeat=n):
            score(WheelMapping(best.order, best.torque_sign, signs))
        best = min(errors, key=score)
        if best == start:
            break
    for key in set(rm.restarts) - cached:  # the mapped recordings' restarts: of no use (and ids get reused)
        del rm.restarts[key]
    ranked = sorted(errors, key=score)
    best, runner = ranked[0], ranked[1]
    gain = score(ident) / max(score(best), 1e-300)
    consistent = best.is_identity or gain < CLEAR_GAIN
    out = {
        "consistent": bool(consistent),
        "best": {**best.to_json(), "score": score(best)},
        "as_recorded": {**ident.to_json(), "score": score(ident)},
        "runner_up": {**runner.to_json(), "score": score(runner)},
        "gain": gain,
        "per_wheel": [
            {"wheel": k, "wheel_rate_rms_as_recorded": wheel_rms[ident][k], "wheel_rate_rms_best": wheel_rms[best][k]}
            for k in range(n)
        ],
        "restarts": int(windows.start.size),
        "horizon_s": float(horizon_s),
        "candidates": len(errors),
        "suggested_columns": None if consistent else suggested_columns(rec, best),
    }
    out["message"] = _message(out, best, runner, score)
    return out


def _windows(rec: RobotRecording, horizon_s: float, max_restarts: int) -> Windows:
    """Restarts every STRIDE_S outside the spans the sanity checks leave out, thinned to ``max_restarts``."""
    w = make_windows(rec, horizon_s, STRIDE_S)
    t0, t1 = rec.t[w.start], rec.t[w.start + w.horizon]
    keep = np.ones(w.start.size, dtype=bool)
    for a, b in excluded_spans(rec):
        keep &= (t1 < a) | (t0 > b)
    w = w.subset(keep)
    if w.start.size > max_restarts:
        pick = np.zeros(w.start.size, dtype=bool)
        pick[np.unique(np.linspace(0, w.start.size - 1, max_restarts).round().astype(int))] = True
        w = w.subset(pick)
    return w


def _untestable(rec: RobotRecording, n: int, windows: Windows, horizon_s: float) -> dict[str, Any]:
    ident = WheelMapping.identity(n).to_json()
    return {
        "consistent": True,
        "best": {**ident, "score": 1.0},
        "as_recorded": {**ident, "score": 1.0},
        "runner_up": None,
        "gain": 1.0,
        "per_wheel": [],
        "restarts": int(windows.start.size),
        "horizon_s": float(horizon_s),
        "candidates": 0,
        "suggested_columns": None,
        "message": f"wiring not checked: {n} wheels (at most {MAX_WHEELS})"
        if n > MAX_WHEELS
        else f"wiring not checked: {windows.start.size} restart(s) outside falls and held-still stretches "
        "(at least 3 needed)",
    }


def _message(out: dict[str, Any], best: WheelMapping, runner: WheelMapping, score) -> str:
    h = f"{out['horizon_s']:g} s"
    if out["consistent"] and best.is_identity:
        return (
            f"wiring consistent with the model: the recorded wheel order and signs predict the {h} response to the "
            f"commanded torques best ({out['restarts']} restarts, {out['candidates']} mappings; the next best, "
            f"{runner.describe()}, {score(runner) / score(best):.3g}x worse)"
        )
    if out["consistent"]:
        return (
            f"wiring not contradicted: {best.describe()} predicts the {h} response only {out['gain']:.3g}x better "
            f"than the recorded mapping (under {CLEAR_GAIN:g}x: not decisive)"
        )
    return (
        f"wiring contradicts the model: {best.describe()} predicts the {h} response to the commanded torques "
        f"{out['gain']:.3g}x better than the recorded wheel order and signs ({out['restarts']} restarts); read the "
        "log with the suggested column map (--columns), or check the model's wheel placement"
    )


def suggested_columns(rec: RobotRecording, c: WheelMapping) -> dict[str, Any]:
    """The column map (``--columns`` JSON) that reads the log of ``rec`` through the mapping ``c``: the log's own map
    (``rec.meta["column_map"]``, if it was read through one) with its wheel fields re-pointed and signed."""
    old = rec.meta.get("column_map") or {}
    fields: dict[str, Any] = {k: dict(v) for k, v in (old.get("fields") or {}).items()}
    n = rec.n_wheels
    wheel = {f"{g}_{k}" for g in WHEEL_FIELDS for k in range(n)}
    new = {f: v for f, v in fields.items() if f not in wheel}
    present = [g for g in WHEEL_FIELDS if getattr(rec, g) is not None]
    for g in present:
        for k in range(n):
            j = c.order[k]
            sign = c.torque_sign[k] if g in ("tau_cmd", "tau_meas") else c.state_sign[k]
            new[f"{g}_{k}"] = _signed(fields.get(f"{g}_{j}", {"column": f"{g}_{j}"}), sign, k)
    out: dict[str, Any] = {"fields": new}
    if old.get("sep"):
        out["sep"] = old["sep"]
    return out


def _signed(spec: dict[str, Any], sign: int, k: int) -> dict[str, Any]:
    """A field's source times ``sign`` (a wheel rate derived from an angle stays derived, from wheel k's angle)."""
    spec = dict(spec)
    if "derive" in spec:
        return {"derive": f"q_{k}"}
    if "constant" in spec:
        return {"constant": spec["constant"] * sign}
    s = int(spec.get("sign", 1)) * sign
    spec.pop("sign", None)
    if s != 1:
        spec["sign"] = s
    if spec.get("offset"):
        spec["offset"] = spec["offset"] * sign
    return spec


def mapping_from_json(d: dict[str, Sequence[int]]) -> WheelMapping:
    """A :class:`WheelMapping` from its ``to_json`` form (``order``, ``torque_sign``, ``state_sign``)."""
    return WheelMapping(tuple(d["order"]), tuple(d["torque_sign"]), tuple(d["state_sign"]))
