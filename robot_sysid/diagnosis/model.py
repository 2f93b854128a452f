"""The robot model a diagnosis runs against, and the improved model it writes.

:func:`diagnosis_model` picks the model (an MJCF file, a robot description, a fit report, or the
generated asRoBallet robot). The diagnosis predicts with a model without actuator delays (a latency
is one of its effects, applied on the command path); a model that already carries wheel delays is
split into the delay-free model and the delays on the path. ``write_improved`` applies the findings
to the MjSpec (native elements), writes the MJCF with provenance, and :func:`confirm_written`
reloads the file and scores both models on the same held-out restarts.
"""

from __future__ import annotations

import tempfile
from pathlib import Path
from typing import Any

import mujoco
import numpy as np

from model_gen import names as N
from model_gen.identified import generate
from model_gen.robot import build_robot_spec, read_provenance, set_provenance
from model_gen.robot_config import read_robot_config
from robot_sysid.diagnosis.effects import EFFECT_BY_NAME, RobotDiagnosisError, write_effects
from robot_sysid.diagnosis.fit import cost, signal_errors
from robot_sysid.diagnosis.predict import CommandSensorPath, RestModel, predict
from robot_sysid.diagnosis.report import RobotDiagnosis
from robot_sysid.recording import RobotRecording
from sysid.output import write_atomic
from sysid.provenance import sha256_file


def diagnosis_model(
    model: str | None = None, robot_config: str | None = None, fit: str | None = None
) -> tuple[mujoco.MjSpec, dict[str, Any], dict[str, str] | None]:
    """The robot to diagnose against: generated from a fit report (``fit``), from a robot description
    (``robot_config``), read from an MJCF file (``model``), else the generated asRoBallet robot.

    Returns (its MjSpec, the report's ``model`` entry, its provenance input or None for the default robot)."""
    if fit:
        with tempfile.TemporaryDirectory(prefix="ballbot_diag_") as tmp:
            path, _info = generate(fit, out=Path(tmp) / "robot.xml", speed_seconds=0.0)
            spec, _src = load_spec(path)
        return spec, {"model": "generated from fit report", "fit": fit}, {"fit_report": fit, "sha256": sha256_file(fit)}
    if robot_config:
        cfg = read_robot_config(robot_config)
        spec, src = load_spec(None, cfg.params)
        return spec, src, {"robot_config": robot_config, "sha256": cfg.sha256}
    spec, src = load_spec(model)
    return spec, src, ({"model": model, "sha256": src["sha256"]} if model else None)


def load_spec(model: str | Path | None = None, params=None) -> tuple[mujoco.MjSpec, dict[str, Any]]:
    """The MjSpec of ``model`` (an MJCF path), else the generated robot of ``params`` (default asRoBallet)."""
    if model is None:
        spec = build_robot_spec(params)
        return spec, {"model": "generated", "params": "asRoBallet defaults" if params is None else "robot config"}
    path = Path(model)
    if not path.is_file():
        raise RobotDiagnosisError(f"--model {path}: no such file")
    try:
        spec = mujoco.MjSpec.from_file(str(path))
    except Exception as exc:  # noqa: BLE001 - MuJoCo raises ValueError with a multi-line text
        raise RobotDiagnosisError(f"--model {path}: not a loadable MJCF ({str(exc).strip().splitlines()[0]})") from None
    import hashlib

    return spec, {"model": str(path), "sha256": hashlib.sha256(path.read_bytes()).hexdigest()}


def split_delays(spec: mujoco.MjSpec) -> tuple[mujoco.MjModel, CommandSensorPath]:
    """The compiled model without actuator/sensor delays, and the wheel delay as the path's latency."""
    s = spec.copy()
    delays = []
    for a in s.actuators:
        if a.name in N.WHEEL_ACTUATORS:
            delays.append(float(a.delay))
        a.delay = 0.0
        a.nsample = 0
    for se in s.sensors:
        se.delay = 0.0
        se.nsample = 0
    try:
        m = s.compile()
    except ValueError as exc:
        raise RobotDiagnosisError(f"the model does not compile: {str(exc).strip().splitlines()[0]}") from None
    if delays and max(delays) - min(delays) > 1e-9:
        raise RobotDiagnosisError(
            f"the wheel actuators have different delays ({', '.join(f'{d:g}' for d in delays)} s); "
            "the diagnosis takes one wheel latency"
        )
    return m, CommandSensorPath(latency=delays[0] if delays else 0.0)


TORQUE_REFUSE = 20.0  # 99th percentile |torque| / the model's wheel torque limit above this: a unit mix-up


def check_recording_model(rec: RobotRecording, m: mujoco.MjModel) -> list[str]:
    """The recording fits the model: one torque per model wheel, torques within reach of the wheel actuators'
    limits [N m] (far beyond them: a unit mix-up, refused; beyond them: a warning). Returns the warnings."""
    where = rec.source or "the recording"
    wheels = [a for a in range(m.nu) if mujoco.mj_id2name(m, mujoco.mjtObj.mjOBJ_ACTUATOR, a) in N.WHEEL_ACTUATORS]
    if rec.n_wheels != len(wheels):
        raise RobotDiagnosisError(
            f"{where}: the recording has {rec.n_wheels} wheel(s) (tau_cmd_0..tau_cmd_{rec.n_wheels - 1}), the "
            f"model {len(wheels)}; record every wheel of this robot, or diagnose against a model with "
            f"{rec.n_wheels} wheels"
        )
    limits = [_torque_limit(m, a) for a in wheels]
    if not limits or None in limits:
        return []
    limit = min(limits)
    notes = []
    for name in ("tau_cmd", "tau_meas"):
        tau = getattr(rec, name)
        if tau is None:
            continue
        peak = float(np.percentile(np.abs(tau), 99))
        ratio = peak / limit
        if ratio > TORQUE_REFUSE:
            unit = _likely_unit(ratio)
            raise RobotDiagnosisError(
                f"{where}: {name} reaches {peak:.4g} (99th percentile of |{name}|), {ratio:.0f}x the model's "
                f"wheel torque limit {limit:.4g} N m: {unit} (a --columns map converts to N m)"
            )
        if name == "tau_cmd" and ratio > 1.0 + 1e-9:
            notes.append(
                f"{where}: tau_cmd exceeds the model's wheel torque limit {limit:.4g} N m ({peak:.4g} at the "
                "99th percentile); the model clips it"
            )
    return notes


def wheel_torque_limits(m: mujoco.MjModel) -> list[float] | None:
    """The wheel actuators' command bounds in ``tau_cmd``'s units (N m; the duty for duty-driven dcmotor wheels),
    in wheel order; None when one is unlimited."""
    wheels = [a for a in range(m.nu) if mujoco.mj_id2name(m, mujoco.mjtObj.mjOBJ_ACTUATOR, a) in N.WHEEL_ACTUATORS]
    limits = [_torque_limit(m, a) for a in wheels]
    return None if not limits or None in limits else [float(v) for v in limits]


def _likely_unit(ratio: float) -> str:
    """The torque unit a ratio of the recorded peak to the actuator limit suggests (N cm: 0.01 N m)."""
    if ratio <= 100.0:
        return "torques in N cm (scale 0.01) or mN m (scale 0.001)?"
    if ratio <= 2000.0:
        return "torques in mN m (scale 0.001)?"
    return "a wrong unit or scale?"


def _torque_limit(m: mujoco.MjModel, a: int) -> float | None:
    """The actuator's bound on what a recording's ``tau_cmd`` holds for it: a torque motor's torque [N m] (its
    control range times its gear, or its force range); a dcmotor's control range itself (its ctrl is the duty
    or voltage the log records, not a torque). None if unlimited."""
    bounds = []
    dc = m.actuator_gaintype[a] == mujoco.mjtGain.mjGAIN_DCMOTOR
    if m.actuator_ctrllimited[a]:
        gear = 1.0 if dc else abs(float(m.actuator_gear[a, 0]))
        bounds.append(float(np.max(np.abs(m.actuator_ctrlrange[a]))) * gear)
    if m.actuator_forcelimited[a] and not dc:
        bounds.append(float(np.max(np.abs(m.actuator_forcerange[a]))))
    return min(bounds) if bounds and min(bounds) > 0 else None


def write_improved(spec: mujoco.MjSpec, report: dict, out: str | Path, provenance: dict) -> tuple[Path, list[str]]:
    """Write ``spec`` with the report's findings applied (native elements) to ``out``; returns (path, notes)."""
    findings = report.get("findings") or []
    effects = tuple(EFFECT_BY_NAME[f["effect"]] for f in findings)
    values = {f["effect"]: f["params"] for f in findings}
    s = spec.copy()
    notes = write_effects(s, effects, values)
    info = {}
    try:
        m0 = s.compile()
        info = read_provenance(m0)
    except Exception:  # noqa: BLE001 - a model without provenance text
        info = {}
    info["robot_diagnosis"] = {"findings": values, "changes": notes, **provenance}
    set_provenance(s, info)
    out = Path(out)
    out.parent.mkdir(parents=True, exist_ok=True)
    try:
        s.compile()
        write_atomic(out, s.to_xml())
    except ValueError as exc:
        raise RobotDiagnosisError(f"--write-model: the improved model does not compile ({exc})") from None
    return out, notes


def confirm_written(
    path: str | Path, nominal_m: mujoco.MjModel, nominal_path: CommandSensorPath, report: dict, result: RobotDiagnosis
) -> dict[str, Any]:
    """Both models scored on the held-out restarts of ``result``: the nominal one and the written file (reloaded)."""
    rec, windows, test, scales = result.rec, result.windows, result.test, result.scales
    spec = mujoco.MjSpec.from_file(str(path))
    m1, path1 = split_delays(spec)
    for f in report.get("findings") or []:
        e = EFFECT_BY_NAME[f["effect"]]
        if e.on_spec is None and e.on_path is not None:  # not in the MJCF: carried on the path
            path1 = e.on_path(path1, f["params"])
    wte = windows.subset(test)
    p0 = predict(RestModel.build(nominal_m), [nominal_m], [nominal_path], rec, wte)[0]
    p1 = predict(RestModel.build(m1), [m1], [path1], rec, wte)[0]
    return {
        "model": str(path),
        "restarts_heldout": int(test.sum()),
        "heldout_cost_nominal": cost(p0, scales),
        "heldout_cost_improved": cost(p1, scales),
        "heldout_nrmse_nominal": signal_errors(p0, scales),
        "heldout_nrmse_improved": signal_errors(p1, scales),
        "not_in_mjcf": [f["effect"] for f in report.get("findings") or [] if not EFFECT_BY_NAME[f["effect"]].native],
    }
