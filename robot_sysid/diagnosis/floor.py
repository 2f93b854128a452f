"""The prediction error a correct model would still show: the model-consistent floor.

Restarting from sensors is not exact even for a perfect model: the sensors are noisy and
quantised, and the roller rates, the ball's spin and the contact forces are inferred, not
measured. To know how large the error of a correct model is on *this* recording, the model is
made to play the real robot: from each restart the model runs the recorded torques for one
horizon, its state there is read through the same sensors (noise at the levels estimated from
the recording, wheel quantisation), rebuilt by the same restart code, and predicted one more
horizon; the error against the model's own continuation is the floor. A model error shows as
an excess over this floor.
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import mujoco
import mujoco.rollout
import numpy as np

from model_gen.names import FREE_ANG, FREE_QUAT, at
from model_gen.rotations import euler_zyx_from_quats, mat_from_quat, quat_from_mat, rot_from_euler_zyx
from robot_sysid.diagnosis.predict import (
    CommandSensorPath,
    Prediction,
    Readings,
    RestModel,
    Windows,
    restart_state,
    restart_states,
    rollout_signals,
    rollout_states,
)
from robot_sysid.recording import RobotRecording


@dataclass(frozen=True)
class SensorNoise:
    """White-noise levels of the recorded sensors, from their third differences [signal units]."""

    tilt: float  # rad, per IMU orientation axis
    gyro: np.ndarray  # rad/s per axis
    wheel_rate: np.ndarray  # rad/s per wheel
    wheel_angle: np.ndarray  # rad per wheel
    position: float  # m

    def to_json(self) -> dict:
        return {
            "tilt_rad": self.tilt,
            "gyro_rad_s": [float(v) for v in self.gyro],
            "wheel_rate_rad_s": [float(v) for v in self.wheel_rate],
            "wheel_angle_rad": [float(v) for v in self.wheel_angle],
            "position_m": self.position,
        }


def _d3_std(x: np.ndarray) -> np.ndarray:
    """White-noise std from the third difference (variance 20 sigma^2), robust (median absolute deviation)."""
    d3 = np.diff(np.asarray(x, float), n=3, axis=0)
    mad = np.median(np.abs(d3 - np.median(d3, axis=0)), axis=0) * 1.4826
    return mad / np.sqrt(20.0)


def estimate_sensor_noise(rec: RobotRecording) -> SensorNoise:
    eul = euler_zyx_from_quats(rec.quat)
    return SensorNoise(
        tilt=float(np.mean(_d3_std(eul[:, :2]))),
        gyro=_d3_std(rec.gyro),
        wheel_rate=_d3_std(rec.qd),
        wheel_angle=_d3_std(rec.q),
        position=float(np.mean(_d3_std(rec.xy))) if rec.xy is not None else 0.0,
    )


def consistency_floor(
    rm: RestModel,
    m: mujoco.MjModel,
    path: CommandSensorPath,
    rec: RobotRecording,
    windows: Windows,
    noise: SensorNoise,
    seed: int = 0,
    nthread: int = 2,
) -> Prediction:
    """The model's error against itself after a sensor round trip (see the module text), per window."""
    rng = np.random.default_rng(seed)
    idx = rm.idx
    H = windows.horizon
    ok = windows.start + 2 * H + 1 < len(rec.t)
    w1 = windows.subset(ok)
    # first leg: the model from the recorded restarts, recorded torques, one horizon
    init = restart_states(rm, m, rec, w1, path)
    state, nstep = rollout_states(rm, m, path, rec, w1, init, nthread)
    # the model state at (about) the sample k + H, read through the sensors
    h = float(m.opt.timestep)
    k2 = w1.start + H
    steps = np.clip(np.round((rec.t[k2] - rec.t[w1.start]) / h).astype(int) - 1, 0, nstep - 1)
    s2 = state[np.arange(len(w1.start)), steps]
    nq = m.nq
    qpos, qvel = s2[:, 1 : 1 + nq], s2[:, 1 + nq : 1 + nq + m.nv]
    S = rm.S_imu @ path.imu_rotation()
    n = len(w1.start)
    quat = np.empty((n, 4))
    for i in range(n):
        Rt = mat_from_quat(qpos[i, at(idx.torso_qadr, FREE_QUAT)])
        e = rng.normal(0.0, noise.tilt, size=3)
        quat[i] = quat_from_mat(Rt @ S @ rot_from_euler_zyx(e[0], e[1], e[2]))
    gyro = np.einsum("ji,nj->ni", S, qvel[:, at(idx.torso_dadr, FREE_ANG)]) + np.asarray(path.gyro_bias)
    gyro = gyro + rng.normal(0.0, 1.0, size=gyro.shape) * noise.gyro
    wq = qpos[:, rm.wheel_qadr] + rng.normal(0.0, 1.0, size=(n, len(rm.wheel_qadr))) * noise.wheel_angle
    wqd = qvel[:, list(idx.wheel_dofs)] + rng.normal(0.0, 1.0, size=(n, len(rm.wheel_qadr))) * noise.wheel_rate
    xy = qpos[:, idx.ball_qadr : idx.ball_qadr + 2]
    readings = Readings(rec.t[k2], wq, wqd, quat, gyro, xy + rng.normal(0.0, noise.position, size=xy.shape))
    # second leg, truth: the first rollout continued (its restart at k2 is the exact state)
    init_true = s2.copy()
    init_true[:, 0] = rec.t[k2] - rec.t[0]
    # second leg, rebuilt: the restart code on the sensor readings
    init_rebuilt = np.stack([restart_state(rm, m, readings, i, path, rm.data[0]) for i in range(n)])
    w2 = replace(w1, start=k2)
    truth = rollout_signals(rm, m, path, rec, w2, init_true, nthread)
    rebuilt = rollout_signals(rm, m, path, rec, w2, init_rebuilt, nthread)
    res = {s: rebuilt[s] - truth[s] for s in rebuilt if s in truth}
    # measurement noise of the compared samples (yaw and position are differences from the restart sample)
    noise_of = {
        "tilt": noise.tilt,
        "gyro": noise.gyro,
        "wheel_rate": noise.wheel_rate,
        "yaw": np.sqrt(2.0) * noise.tilt,
        "position": np.sqrt(2.0) * noise.position,
    }
    for s in res:
        res[s] = res[s] + rng.normal(0.0, 1.0, size=res[s].shape) * np.asarray(noise_of[s])
    res["yaw"] = (res["yaw"] + np.pi) % (2 * np.pi) - np.pi
    return Prediction(residual=res, windows=w2, predicted=rebuilt, measured=truth)
