"""Replay held-out servo recordings on the MuJoCo pendulum rig with the identified actuator.

The rig is :func:`model_gen.bench_rig.build_pendulum_spec` (the arm's mass, length and inertia as
bodies, gravity the rig's); the identified model goes in through the mapping table
(:func:`model_gen.mjcf_mapping.apply_model`, ``coulomb_viscous+dc_motor[+effect]``): the joint's
armature is the motor-side J, frictionloss Dc, damping Dv, and the actuator MuJoCo's native
``dcmotor`` with ``input="voltage"`` (torque kt/R*(V - kt*qd)); LuGre and cogging are the dcmotor's own
elements. Effects without a native element are left out of the MJCF (the MuJoCo replay is then the model
without them; a Coulomb asymmetry as its mean frictionloss, a friction drift as Dc at the held-out samples'
mean time, a position-dependent friction as Dc plus its offset averaged over their angles) and named in
``not_native``:
the table's approximations are made for a torque-commanded motor (``load_dependent_friction``'s
gear x (1 - Kl) would also scale a dcmotor's back-EMF).

MuJoCo's position actuator is not the servo's law, so the firmware loop runs here, per firmware
tick, on the *simulated* angle and velocity: V = :func:`tribology.servo.firmware_voltage` (goal,
torque enable, supply replayed on the tick grid as :mod:`sysid.fit.servo_sim` does), held over the
tick. With torque off and an open bridge (``coast``) no current flows: the dcmotor's resistance is
set to an open circuit, so it gives no torque and no back-EMF damping. The simulated angle is read
at the sample times.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import mujoco
import numpy as np

from model_gen import names as N
from model_gen.bench_rig import build_pendulum_spec
from model_gen.mjcf_mapping import EFFECTS, Target, apply_model
from sysid.fit.servo_sim import ServoRun, servo_run, simulate_batch
from sysid.output import write_atomic
from sysid.recording.base import Recording
from sysid.recording.servo import rig_from_meta
from tribology import ComposedModel, effect_by_name
from tribology.servo import firmware_voltage

MAX_TIMESTEP = 0.0005  # s, MuJoCo step: at most this, an integer fraction of the firmware tick
FRICTION_TIMECONST_STEPS = 4  # frictionloss constraint time constant [MuJoCo steps]: stiff, stable at the step
OPEN_BRIDGE_OHM = 1e12  # ohm, the dcmotor's resistance while torque is off with the bridge open (coast)


def servo_rig_spec(
    recording: Recording, model_name: str, values: Mapping[str, float], tick: float
) -> tuple[mujoco.MjSpec, list[str], float]:
    """(MjSpec of the recording's pendulum rig with the identified actuator, mapping notes, timestep [s])."""
    rig = rig_from_meta(recording.meta, recording.label)
    spec = build_pendulum_spec(rig, provenance={"servo_model": model_name, "values": dict(values)})
    steps = max(1, math.ceil(tick / MAX_TIMESTEP - 1e-9))
    timestep = tick / steps
    spec.option.timestep = timestep
    target = Target(spec, N.wheel_joint(0), N.wheel_actuator(0), timestep, 0.0, float(values["J"]))
    notes = apply_model(model_name, target, values)
    spec.joint(N.wheel_joint(0)).solref_friction = [FRICTION_TIMECONST_STEPS * timestep, 1.0]
    notes.append(f"{N.wheel_joint(0)}: solreffriction = ({FRICTION_TIMECONST_STEPS * timestep:.4g} s, 1)")
    return spec, notes, timestep


def replay_servo(model: mujoco.MjModel, run: ServoRun) -> np.ndarray:
    """Simulated angle [rad] at the run's sample times, the firmware loop closed on MuJoCo's state.

    Torque off with an open bridge sets the dcmotor's resistance to :data:`OPEN_BRIDGE_OHM`: no current, no
    back-EMF torque, while a friction the dcmotor carries (LuGre) still acts; a braking driver keeps 0 V."""
    data = mujoco.MjData(model)
    jid = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_JOINT, N.wheel_joint(0))
    aid = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_ACTUATOR, N.wheel_actuator(0))
    qadr, vadr = model.jnt_qposadr[jid], model.jnt_dofadr[jid]
    R = float(model.actuator_gainprm[aid, 0])
    data.qpos[qadr], data.qvel[vadr] = run.q0, run.qd0
    mujoco.mj_forward(model, data)
    steps = max(1, int(round(run.h / model.opt.timestep)))
    Q = np.empty(run.n_ticks + 1)
    for j in range(run.n_ticks):
        q, qd = float(data.qpos[qadr]), float(data.qvel[vadr])
        Q[j] = q
        on = run.enable[j] > 0.5
        volts = firmware_voltage(run.goal[j], q, qd, run.supply[j], on, run.kp_duty, run.kd_duty, run.max_duty)
        data.ctrl[aid] = volts
        model.actuator_gainprm[aid, 0] = R if on or run.brakes else OPEN_BRIDGE_OHM
        for _ in range(steps):
            mujoco.mj_step(model, data)
    Q[-1] = float(data.qpos[qadr])
    model.actuator_gainprm[aid, 0] = R
    x = run.t / run.h
    k = np.minimum(np.floor(x).astype(int), run.n_ticks - 1)
    f = x - k
    return (1.0 - f) * Q[k] + f * Q[k + 1]


def _heldout_runs(recordings: Sequence[Recording], holdout: Mapping[str, Any]) -> list[tuple[ServoRun, np.ndarray]]:
    """(run, scored-sample mask) of every held-out recording (whole recordings, or each one's tail)."""
    out = []
    for rec in recordings:
        if rec.label not in holdout["recordings"]:
            continue
        run = servo_run(rec)
        if holdout["by"] == "time":
            mask = run.t >= (1.0 - float(holdout["fraction"])) * run.t[-1]
        else:
            mask = np.ones(run.t.size, bool)
        out.append((run, mask))
    return out


def _mae(pairs: Sequence[tuple[np.ndarray, ServoRun, np.ndarray]]) -> float:
    err = np.concatenate([np.abs(s - run.q)[m] for s, run, m in pairs])
    return 1000.0 * float(np.mean(err))


def _written_values(
    values: Mapping[str, float], effects: Sequence[str], pairs: Sequence[tuple[ServoRun, np.ndarray]]
) -> dict[str, float]:
    """The values the MJCF is written with: effects that are not native folded into a constant frictionloss Dc
    [N m] at the held-out samples' operating point (a Coulomb asymmetry as its mean; a friction drift at the
    scored samples' mean time; a position-dependent friction's offset averaged over their angles)."""
    out = dict(values)
    if "coulomb_asymmetry" in effects:
        out["Dc"] = 0.5 * (float(values["Dc_pos"]) + float(values["Dc_neg"]))
    t = np.concatenate([run.t[m] for run, m in pairs])
    q = np.concatenate([run.q[m] for run, m in pairs])
    if "friction_drift" in effects:
        out["Dc"] = max(float(out["Dc"]) + float(values["Dc_rate"]) * float(np.mean(t)), 0.0)
    if "position_dependent_friction" in effects:
        profile = effect_by_name("position_dependent_friction")
        out["Dc"] = max(float(out["Dc"]) + float(np.mean(profile.offset(values, q, np))), 0.0)
    return out


def mujoco_replay(
    recordings: Sequence[Recording], report: Mapping[str, Any], out: str | Path | None = None
) -> dict[str, Any]:
    """Held-out MAE [mrad] of the MuJoCo replay next to the reference simulator's, baseline and final model.

    Both use the training-part values the diagnosis scored held out (``baseline.params``,
    ``final_model.train_params``). ``out``: write the final model's rig MJCF there.
    """
    first = next(r for r in recordings if r.label in report["holdout"]["recordings"])
    if rig_from_meta(first.meta, first.label).kind != "pendulum":
        return {"skipped": "the recordings' rig is not a pendulum (the replay builds the pendulum rig)"}
    pairs = _heldout_runs(recordings, report["holdout"])
    rows: dict[str, Any] = {}
    written = None
    for key, model_name, values in (
        ("baseline", "coulomb_viscous+dc_motor", report["baseline"]["params"]),
        ("final", report["final_model"]["model"], report["final_model"]["train_params"]),
    ):
        effects = model_name.split("+")[2:]
        native = [e for e in effects if EFFECTS[e].native]
        written_model = "+".join(["coulomb_viscous", "dc_motor", *native])
        mjcf_values = _written_values(values, effects, pairs)
        spec, notes, timestep = servo_rig_spec(first, written_model, mjcf_values, pairs[0][0].h)
        model = spec.compile()
        mj = [(replay_servo(model, run), run, m) for run, m in pairs]
        friction = ComposedModel([effect_by_name(e) for e in effects])
        sims = simulate_batch(friction, [run for run, _ in pairs], [values])[0]
        ref = [(s, run, m) for s, (run, m) in zip(sims, pairs)]
        rows[key] = {
            "model": model_name,
            "mjcf_model": written_model,
            "heldout_mae_mrad_mujoco": _mae(mj),
            "heldout_mae_mrad_reference": _mae(ref),
            "not_native": [e for e in effects if not EFFECTS[e].native],
            "notes": notes,
        }
        if key == "final" and out is not None:
            write_atomic(out, spec.to_xml())
            written = str(out)
    return {
        **rows,
        "timestep_s": timestep,
        "recordings": [run.label for run, _ in pairs],
        "model_path": written,
        "law": "firmware P(D) loop per tick on the simulated angle, dcmotor input=voltage (coast: open circuit)",
    }
