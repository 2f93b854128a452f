"""Replay a recording's torque command on the MuJoCo bench rig.

Timing matches the reference bench simulator (``tribology.BenchSimulator``):
sample k reports the state at t_k, then ``tau_cmd[k]`` is applied and held
until t_{k+1}; MuJoCo takes ``round(dt_k / timestep)`` steps per sample.
"""

from __future__ import annotations

from dataclasses import dataclass

import mujoco
import numpy as np

from model_gen import names as N


@dataclass
class ReplayTrace:
    """Simulated wheel angle [rad], velocity [rad/s] and applied joint torque [N m] at the recording's sample times."""

    t: np.ndarray
    tau_cmd: np.ndarray
    q: np.ndarray
    qd: np.ndarray
    tau_applied: np.ndarray
    steps_per_sample: int


def replay_torque(
    model: mujoco.MjModel,
    t: np.ndarray,
    tau_cmd: np.ndarray,
    q0: float = 0.0,
    qd0: float = 0.0,
    joint: str = N.wheel_joint(0),
    actuator: str = N.wheel_actuator(0),
) -> ReplayTrace:
    """Run ``tau_cmd`` [N m] (held from t[k] to t[k+1]) on ``model`` and sample the wheel at ``t`` [s]."""
    t = np.asarray(t, float)
    tau_cmd = np.asarray(tau_cmd, float)
    data = mujoco.MjData(model)
    jid = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_JOINT, joint)
    aid = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_ACTUATOR, actuator)
    if jid < 0 or aid < 0:
        raise KeyError(f"model needs joint {joint!r} and actuator {actuator!r}")
    qadr, vadr = model.jnt_qposadr[jid], model.jnt_dofadr[jid]
    data.qpos[qadr] = q0
    data.qvel[vadr] = qd0
    mujoco.mj_forward(model, data)
    h = model.opt.timestep
    dts = np.diff(t, append=t[-1] + (t[-1] - t[-2] if t.size > 1 else h))
    n = t.size
    q, qd, tau_app = np.empty(n), np.empty(n), np.empty(n)
    steps = max(1, int(round(float(np.median(dts)) / h)))
    for k in range(n):
        q[k] = data.qpos[qadr]
        qd[k] = data.qvel[vadr]
        tau_app[k] = data.qfrc_actuator[vadr]
        data.ctrl[aid] = tau_cmd[k]
        for _ in range(max(1, int(round(dts[k] / h)))):
            mujoco.mj_step(model, data)
    return ReplayTrace(t=t, tau_cmd=tau_cmd, q=q, qd=qd, tau_applied=tau_app, steps_per_sample=steps)


def replay_recording(model: mujoco.MjModel, recording) -> ReplayTrace:
    """Replay a :class:`sysid.recording.Recording` from its first measured state."""
    return replay_torque(
        model, recording.t - recording.t[0], recording.tau_cmd, float(recording.q[0]), float(recording.qd[0])
    )


def as_recording(trace: ReplayTrace, source: str = "<mujoco bench replay>", motor: str = "1"):
    """Wrap a replay as a noise-free :class:`sysid.recording.Recording` (for breakaway detection etc.)."""
    from sysid.recording.base import Recording

    return Recording(
        t=trace.t,
        tau_cmd=trace.tau_cmd,
        q=trace.q,
        qd=trace.qd,
        motor=motor,
        meta={"synthetic": True, "generator": "model_gen.replay"},
        source=source,
    )
