"""Identified values in the model: read fit reports, apply them through the mapping table,
tune the softness of MuJoCo's dry friction, and generate MJCF files with provenance.

MuJoCo's joint ``frictionloss`` is a soft constraint: below breakaway it can
creep. :func:`tune_friction_softness` measures, on the bench rig with the
target model's own solver options, (a) the creep velocity under a steady torque
of 0.8*Dc and (b) the breakaway torque of a ramp replay read with the same
detector as the fit (``sysid.breakaway``), and picks the softest
``solreffriction``/``solimpfriction`` on a fixed ladder that creeps no more than
the recording does (or than the encoder can resolve) and breaks away within
tolerance of the fitted breakaway.
"""

from __future__ import annotations

import json
import math
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import mujoco
import numpy as np

from model_gen import names as N
from model_gen.bench_rig import build_bench_spec, build_pendulum_spec, wheel_own_inertia
from model_gen.mjcf_mapping import MappingError, Target, apply_model
from model_gen.params import ModelGenError, RobotParams
from model_gen.replay import as_recording, replay_torque
from model_gen.robot import build_robot_spec, measure_speed, set_provenance, settled_ball_offset, wheel_names
from sysid.fit.report import read_report, report_blocks
from sysid.output import write_atomic
from sysid.provenance import now_utc, sha256_file, tool_version
from tribology.errors import BallbotError, ReportError
from tribology.rig import BenchRig

CREEP_TORQUE_FRACTION = 0.8
# Encoder resolution of the RobStride angle field (+-4 pi over 16 bits) [rad].
Q_STEP = 8.0 * math.pi / 65535.0


@dataclass
class WheelFit:
    """Identified values for one motor, with where they came from."""

    motor: str
    model: str
    values: dict[str, float]
    breakaway: dict[str, float | None]
    report_path: str
    report_sha256: str
    recordings: list[dict[str, Any]] = field(default_factory=list)


def load_fits(reports: Sequence[str | Path | dict]) -> list[WheelFit]:
    """Fit reports (paths, or reports already read with :func:`sysid.fit.report.read_report`) as one
    :class:`WheelFit` per motor block, in report then motor order."""
    fits: list[WheelFit] = []
    for raw in reports:
        report = raw if isinstance(raw, dict) else read_report(raw)
        for block in report_blocks(report):
            fits.append(
                WheelFit(
                    block.motor,
                    block.model,
                    block.values,
                    block.breakaway,
                    str(report["path"]),
                    str(report["sha256"]),
                    block.recordings,
                )
            )
    return fits


def assign_wheels(fits: list[WheelFit], n_wheels: int = 3) -> list[WheelFit]:
    """One fit for every wheel: a single motor block is used for all wheels, three blocks map to wheel_0..2 in order."""
    if len(fits) == 1:
        return fits * n_wheels
    if len(fits) == n_wheels:
        return fits
    raise ModelGenError(
        f"--fit gave {len(fits)} motor fits; give one (used for every wheel) or {n_wheels} "
        "(wheel_0, wheel_1, wheel_2 in order)"
    )


# --- creep of the recording -----------------------------------------------------------------------------------------
def recording_creep(recordings: Sequence[Any], breakaway: float) -> dict[str, float]:
    """Largest drift rate [rad/s] of the wheel angle while |tau_cmd| stays below 0.8*breakaway.

    Uses the second half of every such stretch longer than 0.5 s (the first half
    lets a coasting wheel stop). The encoder's resolution over that stretch is
    reported as the floor of what can be told apart from zero.
    """
    worst, floor, n = 0.0, math.inf, 0
    for rec in recordings:
        mask = np.abs(rec.tau_cmd) < CREEP_TORQUE_FRACTION * breakaway
        d = np.diff(np.concatenate([[0], mask.astype(np.int8), [0]]))
        for a, b in zip(np.flatnonzero(d == 1), np.flatnonzero(d == -1)):
            if rec.t[b - 1] - rec.t[a] < 0.5:
                continue
            mid = (a + b) // 2
            T = float(rec.t[b - 1] - rec.t[mid])
            worst = max(worst, abs(float(rec.q[b - 1] - rec.q[mid])) / T)
            floor = min(floor, Q_STEP / T)
            n += 1
    if n == 0:
        return {"creep": math.nan, "resolution": math.nan, "windows": 0}
    return {"creep": worst, "resolution": floor, "windows": n}


def allowed_creep(fit: WheelFit) -> dict[str, Any]:
    """Creep [rad/s] the model may show: the recording's (or the encoder resolution when the recording is not found)."""
    from sysid.recording.load import load_recordings

    tau_b = fit.breakaway.get("pos") or fit.values["Dc"]
    per_unit = _torque_per_command(fit)  # the recording's tau_cmd is volts for a dc_motor fit
    recs = []
    for r in fit.recordings:
        p = r.get("path")
        if p and Path(p).exists() and (not r.get("sha256") or sha256_file(p) == r["sha256"]):
            recs += [x for x in load_recordings(p) if str(x.motor) == str(fit.motor) or len(fit.recordings) == 1]
    if recs:
        c = recording_creep(recs, tau_b / per_unit)
        if c["windows"]:
            return {"allowed": max(c["creep"], c["resolution"]), "source": "recording", **c}
    return {
        "allowed": Q_STEP / 1.0,
        "source": "encoder resolution over 1 s (recording not available)",
        "creep": math.nan,
        "resolution": Q_STEP,
        "windows": 0,
    }


# --- softness tuning ------------------------------------------------------------------------------------------------
SOFTNESS_LADDER: tuple[tuple[float, float], ...] = (
    (0.9, 0.02),
    (0.95, 0.02),
    (0.99, 0.02),
    (0.99, -4.0),
    (0.99, -2.0),
    (0.995, -2.0),
    (0.999, -2.0),
)
"""(impedance d, time constant [s]; negative = multiples of the time step), softest first."""


def _torque_per_command(fit: WheelFit) -> float:
    """N m per unit of the recording's command: kt/R for a voltage-driven dc_motor fit (at rest), else 1."""
    if "dc_motor" in fit.model.split("+"):
        return fit.values["kt"] / fit.values["R"]
    return 1.0


def _torque_driven(model_name: str) -> str:
    """The model without its dc_motor term: friction softness is tuned with a torque command (the joint's
    frictionloss does not depend on the actuator; at rest the motor is a torque source kt/R*V)."""
    return "+".join(part for part in model_name.split("+") if part != "dc_motor")


def _bench_model(
    p: RobotParams, values: dict[str, float], model_name: str, solref: list[float] | None, solimp: list[float] | None
) -> mujoco.MjModel:
    spec = build_bench_spec(p)
    own = wheel_own_inertia(spec)
    apply_model(
        model_name, Target(spec, N.wheel_joint(0), N.wheel_actuator(0), p.solver.timestep, own, values.get("J")), values
    )
    if solref is not None:
        j = spec.joint(N.wheel_joint(0))
        j.solref_friction = solref
        j.solimp_friction = solimp
    return spec.compile()


def measure_creep(model: mujoco.MjModel, torque: float, settle: float = 0.5, duration: float = 2.0) -> float:
    """Mean |velocity| [rad/s] of the bench wheel under a constant ``torque`` [N m] after ``settle`` s."""
    dt = 0.002
    n = int(round((settle + duration) / dt))
    tr = replay_torque(model, np.arange(n) * dt, np.full(n, torque))
    k = int(round(settle / dt))
    return abs(float(tr.q[-1] - tr.q[k])) / duration


def measure_breakaway(model: mujoco.MjModel, peak: float, rate: float = 0.1) -> dict[str, float | None]:
    """Breakaway torques [N m] of a ramp replay (0 -> +-peak at ``rate`` N m/s), read with sysid's detector."""
    from sysid.experiment.profiles import RampExperiment
    from sysid.fit.breakaway import detect_breakaway

    tau = RampExperiment(rate=rate, peak=peak).profile(500.0)
    tr = replay_torque(model, np.arange(tau.size) / 500.0, tau)
    try:
        b = detect_breakaway([as_recording(tr)])
    except BallbotError:
        return {"pos": None, "neg": None}
    return {"pos": b["pos"]["tau"], "neg": b["neg"]["tau"]}


def tune_friction_softness(p: RobotParams, fit: WheelFit, creep_limit: float | None = None) -> dict[str, Any]:
    """Pick ``solreffriction``/``solimpfriction`` for the wheel joint (module docstring); returns the measurements."""
    Dc = fit.values["Dc"]
    target = fit.breakaway.get("pos") or Dc
    limit = creep_limit if creep_limit is not None else allowed_creep(fit)["allowed"]
    tol = max(0.05 * target, 0.003)
    dt = p.solver.timestep
    tried = []
    best = None
    for d, tc in SOFTNESS_LADDER:
        tc_s = -tc * dt if tc < 0 else tc
        solref, solimp = [tc_s, 1.0], [d, d, 0.001, 0.5, 2.0]
        m = _bench_model(p, fit.values, _torque_driven(fit.model), solref, solimp)
        creep = measure_creep(m, CREEP_TORQUE_FRACTION * Dc)
        brk = measure_breakaway(m, peak=max(2.0 * target, 0.05))
        b_pos = brk["pos"]
        ok = creep <= limit and b_pos is not None and abs(b_pos - target) <= tol
        row = {
            "solreffriction": solref,
            "solimpfriction": solimp,
            "creep": creep,
            "breakaway_pos": b_pos,
            "breakaway_neg": brk["neg"],
            "ok": bool(ok),
        }
        tried.append(row)
        if ok:
            best = row
            break
    if best is None:
        best = min(tried, key=lambda r: r["creep"])
    return {
        **best,
        "creep_limit": limit,
        "breakaway_target": target,
        "breakaway_tolerance": tol,
        "torque_for_creep": CREEP_TORQUE_FRACTION * Dc,
        "tried": len(tried),
    }


# --- generation -------------------------------------------------------------------------------------------------------
def apply_identified(
    spec: mujoco.MjSpec,
    p: RobotParams,
    fits: list[WheelFit],
    joints: Sequence[str],
    tune: bool = True,
    own_inertia: float | None = None,
) -> dict[str, Any]:
    """Write every fit into its wheel joint/actuator of ``spec``; returns provenance (values, notes, tuning).

    ``own_inertia`` [kg m^2]: the inertia of the fit's J that the model already has as bodies (default: the
    joint's own bodies; the pendulum rig passes the free wheel's, whose fit it takes the rotor from)."""
    own = wheel_own_inertia(spec, joints[0]) if own_inertia is None else own_inertia
    out: dict[str, Any] = {"wheels": {}}
    tuned: dict[tuple[str, str], dict[str, Any]] = {}
    for joint, fit in zip(joints, fits):
        try:
            notes = apply_model(
                fit.model,
                Target(spec, joint, f"{joint}_motor", p.solver.timestep, own, fit.values.get("J")),
                fit.values,
            )
        except MappingError as exc:
            field_ = "params.J.value" if "J=" in str(exc) else "model"
            raise ReportError(f"{fit.report_path}: field '{field_}': {exc}") from None
        entry: dict[str, Any] = {
            "motor": fit.motor,
            "model": fit.model,
            "values": fit.values,
            "notes": notes,
            "fit_report": {"path": fit.report_path, "sha256": fit.report_sha256},
            "recordings": fit.recordings,
            "breakaway_fit": fit.breakaway,
        }
        if tune:
            key = (fit.report_sha256, fit.motor)
            if key not in tuned:
                tuned[key] = tune_friction_softness(p, fit)
            t = tuned[key]
            j = spec.joint(joint)
            j.solref_friction = t["solreffriction"]
            j.solimp_friction = t["solimpfriction"]
            entry["friction_softness"] = t
        out["wheels"][joint] = entry
    return out


def generate(
    fit: str | Path | dict | Sequence[str | Path | dict] | None = None,
    kind: str = "robot",
    virtual_joint: bool = False,
    out: str | Path = "model.xml",
    params: RobotParams | None = None,
    primitive: str = "ellipsoid",
    speed_seconds: float = 1.0,
    tune: bool = True,
    rig: BenchRig | None = None,
) -> tuple[Path, dict[str, Any]]:
    """Generate the robot (``kind="robot"``) or bench-rig (``kind="bench"``) MJCF, optionally from fit reports
    (paths, or reports checked by :func:`sysid.fit.report.check_report`).

    ``rig`` (bench only; default the free wheel): a pendulum builds :func:`build_pendulum_spec` with the fit's
    motor on it. A fit report comes from a free-wheel recording, so its J is rotor + wheel: the wheel's own
    inertia is subtracted and the rest (the rotor) is the pendulum joint's armature. A rig's ``added_inertia``
    is added to the armature of the wheel rig (the pendulum's arm body carries it).

    Returns the written path and ``info`` with nq, nv, nu, n_bodies, n_hinges,
    mass [kg], steps_per_s (measured physics steps per second on this core),
    realtime_factor, the file's sha256 and the identification provenance.
    """
    if kind not in ("robot", "bench"):
        raise ModelGenError(f"kind={kind!r} must be 'robot' or 'bench'")
    p = params or RobotParams()
    items = [] if fit is None else ([fit] if isinstance(fit, (str, Path, dict)) else list(fit))
    reports = [x if isinstance(x, dict) else read_report(x) for x in items]
    fits = load_fits(reports)
    if rig is not None and kind != "bench":
        raise ModelGenError("a rig applies to the bench (--bench), not to the robot")
    pendulum = rig is not None and rig.kind == "pendulum"
    if kind == "robot":
        offset = settled_ball_offset(p, primitive) if virtual_joint else None
        spec = build_robot_spec(p, virtual_joint=virtual_joint, primitive=primitive, ball_offset=offset)
        joints = wheel_names()
    else:
        if virtual_joint:
            raise ModelGenError("--virtual-joint applies to the robot, not to the bench rig")
        spec = build_pendulum_spec(rig, p) if pendulum else build_bench_spec(p, primitive=primitive)
        joints = [N.wheel_joint(0)]
    ident: dict[str, Any] = {}
    if fits:
        wheel_fits = assign_wheels(fits, len(joints)) if kind == "robot" else fits[:1]
        if kind == "bench" and len(fits) > 1:
            raise ModelGenError(f"the bench rig has one wheel; --fit gave {len(fits)} motor fits")
        own = wheel_own_inertia(build_bench_spec(p, primitive=primitive)) if pendulum else None
        ident = apply_identified(spec, p, wheel_fits, joints, tune=tune, own_inertia=own)
    if rig is not None and not pendulum and rig.added_inertia:
        spec.joint(joints[0]).armature += rig.added_inertia
    prov = {
        "generator": f"model_gen ({kind})",
        "kind": kind,
        "tool": "ballbot-sysid",
        "version": tool_version(),
        "time": now_utc(),
        "virtual_joint": bool(virtual_joint),
        "roller_primitive": primitive,
        **({"virtual_joint_ball_offset": [float(x) for x in offset]} if kind == "robot" and virtual_joint else {}),
        "params": p.to_json(),
        "fit_reports": [{"path": r["path"], "sha256": r["sha256"]} for r in reports],
        "identified": ident,
        **({"rig": rig.to_json()} if rig is not None else {}),
    }
    set_provenance(spec, prov)
    lines = [f"generated by ballbot-sysid {tool_version()} model_gen ({kind}) at {prov['time']}"]
    for x in prov["fit_reports"]:
        lines.append(f"fit report {x['path']} sha256 {x['sha256']}")
    for joint, e in ident.get("wheels", {}).items():
        v = e["values"]
        lines.append(
            f"{joint}: J={v['J']:.6g} Dc={v['Dc']:.6g} Dv={v['Dv']:.6g} from motor {e['motor']} "
            f"(report sha256 {e['fit_report']['sha256'][:16]}..., recordings "
            + ", ".join(f"{r['path']} sha256 {str(r['sha256'])[:16]}..." for r in e["recordings"])
            + ")"
        )
    spec.comment = "\n".join(lines)
    model = spec.compile()
    out = Path(out)
    write_atomic(out, spec.to_xml())
    n_hinge = int(np.sum(model.jnt_type == mujoco.mjtJoint.mjJNT_HINGE))
    speed = measure_speed(model, seconds=speed_seconds) if speed_seconds > 0 else {}
    info = {
        "path": str(out),
        "sha256": sha256_file(out),
        "kind": kind,
        "nq": int(model.nq),
        "nv": int(model.nv),
        "nu": int(model.nu),
        "n_bodies": int(model.nbody),
        "n_hinges": n_hinge,
        "mass": float(model.body("world").subtreemass[0]),
        **speed,
        "identified": ident,
    }
    return out, info


def info_json(info: dict[str, Any]) -> str:
    return json.dumps(info, indent=2, default=str)
