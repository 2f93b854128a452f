"""The twin's closed loop: the project's LQR (designed on the nominal model) balances the concealed twin
through a command script, its sensors sampled like the real robot's, into a ``RobotRecording``.

Physics at ``timestep`` (0.001 s by default, not the generator's 0.002 s); control at ``rate_hz``,
each period drawn around 1 / rate_hz with standard deviation ``jitter`` [s] and realised in whole
physics steps (a software-timed loop: the recorded ``t`` are the real sample times). At every
control step the sensors are sampled, the controller sees observations built from them, and its
wheel torques go out as RobStride command frames would (u16 torque field, clipped to the
actuator range); they reach the motors ``effects.latency`` later through a command queue at
physics-step resolution.

Recorded per control step (SI units): ``quat`` (world from the tilted IMU frame, w x y z, rotation
noise), ``gyro`` (IMU frame, noise + bias), ``acc`` (IMU frame, optional), ``q``/``qd`` of the
three wheel joints in RobotIndex order as RobStride reply frames carry them (angle: u16 over
+-4 pi rad, unwrapped; rate: noise, then u16 over the motor model's +-velocity range),
``tau_cmd`` (the torque sent, before the latency), ``xy``/``vxy`` (ball centre, world, noise;
optional ``localisation``), ``cmd_vel`` (vx, vy, wz commanded, heading frame) and the head and arm
joint angles (``arms``). ``meta["truth"]`` states the concealed physics; a diagnosis never reads it.
"""

from __future__ import annotations

import collections
import dataclasses
import math
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import mujoco
import numpy as np

from model_gen import names as N
from model_gen.index import RobotIndex, com_in_torso
from model_gen.params import RobotParams
from model_gen.robot import build_robot_spec
from model_gen.rotations import euler_zyx, mat_from_quat, quat_from_mat
from model_gen.state import upright_data
from rl.benchmark.trials import calibrate
from rl.control.linearize import linearize
from rl.control.lqr import LQRController, LQRDesign, design, design_model
from rl.tasks import TILT_LIMIT, Observation, TrialSpec, physics_steps
from rl.twin.effects import TWIN_TIMESTEP, ConcealedEffects, twin_model
from rl.twin.script import BalanceScript
from sysid.can.protocol import AngleUnwrapper, float_to_u16, scale_for, u16_to_float, wrap_angle
from sysid.errors import BallbotError

SCHEMA = "ballbot-sysid/twin/1"


class TwinError(BallbotError):
    """A bad twin run request (rate, jitter, timestep, noise)."""


class TwinFallError(BallbotError):
    """The twin fell (|roll| or |pitch| beyond the benchmark's 20 deg): the recording is not useful.

    ``recording`` holds what was recorded up to the fall (``meta["fallen"]`` says when and how).
    """

    exit_code = 3

    def __init__(self, message: str, recording: Any = None):
        super().__init__(message)
        self.recording = recording


@dataclass(frozen=True)
class SensorNoise:
    """Standard deviations of the sensor noise (SI units), white and Gaussian, drawn per sample.

    quat: rotation noise of the orientation [rad per axis]; gyro [rad/s]; qd: wheel rate before
    quantisation [rad/s]; acc [m/s^2]; xy, vxy: localisation of the ball centre [m, m/s]; v_B,
    p_iphone: the controller's velocimeter [m/s] and phone position [m]. The wheel angle carries only
    its quantisation.
    """

    quat: float = 1e-3
    gyro: float = 3e-3
    qd: float = 5e-3
    acc: float = 0.02
    xy: float = 2e-3
    vxy: float = 5e-3
    v_B: float = 5e-3
    p_iphone: float = 2e-3

    def __post_init__(self) -> None:
        for f in dataclasses.fields(self):
            v = getattr(self, f.name)
            if not (isinstance(v, (int, float)) and math.isfinite(v) and v >= 0):
                raise TwinError(f"sensor noise {f.name}={v!r} must be a finite number >= 0")

    def to_json(self) -> dict[str, float]:
        return {f.name: float(getattr(self, f.name)) for f in dataclasses.fields(self)}


@dataclass(frozen=True)
class Quantiser:
    """The u16 fields of a RobStride reply/command frame for one motor model (sysid.can.protocol's grid)."""

    angle_max: float
    velocity_max: float
    torque_max: float

    @classmethod
    def for_model(cls, motor_model: str) -> Quantiser:
        s = scale_for(motor_model)
        return cls(s.angle_max, s.velocity_max, s.torque_max)

    def angle(self, q: float) -> float:
        """The wrapped angle field as the motor reports it [rad]."""
        a = self.angle_max
        return u16_to_float(float_to_u16(wrap_angle(q, a), -a, a), -a, a)

    def velocity(self, qd: float) -> float:
        v = self.velocity_max
        return u16_to_float(float_to_u16(qd, -v, v), -v, v)

    def torque(self, tau: float) -> float:
        x = self.torque_max
        return u16_to_float(float_to_u16(tau, -x, x), -x, x)

    def steps(self) -> dict[str, float]:
        """Resolution (one u16 step) of each field [rad, rad/s, N m]."""
        return {
            "q": 2 * self.angle_max / 65535,
            "qd": 2 * self.velocity_max / 65535,
            "tau_cmd": 2 * self.torque_max / 65535,
        }


def small_rotation(v: np.ndarray) -> np.ndarray:
    """Rotation matrix exp([v]x) of a rotation vector ``v`` [rad]."""
    q = np.zeros(4)
    mujoco.mju_axisAngle2Quat(q, v / max(np.linalg.norm(v), 1e-300), float(np.linalg.norm(v)))
    return mat_from_quat(q)


@dataclass
class TwinSetup:
    """What a user has before the run: the nominal model, the LQR designed on it, its calibration."""

    nominal: mujoco.MjModel
    design: LQRDesign
    calib: Any  # rl.tasks.Calibration
    com_B: np.ndarray
    control_dt: float


def nominal_setup(params: RobotParams | None = None, rate_hz: float = 100.0, lqr: LQRDesign | None = None) -> TwinSetup:
    """The nominal model (the generator's, at its own timestep), the LQR on it at ``rate_hz`` and the calibration
    a user would measure on it (IMU mounting as designed: the twin's tilt stays concealed)."""
    p = params or RobotParams()
    m = build_robot_spec(p, virtual_joint=False).compile()
    dt = 1.0 / rate_hz
    n = physics_steps(m, dt)
    if abs(n * m.opt.timestep - dt) > 1e-9:  # a control period that is not whole generator steps
        m.opt.timestep = dt / n
    if lqr is None:
        lqr = design(m, lin=linearize(design_model(m), control_dt=dt))
    elif abs(lqr.dt - dt) > 1e-9:
        raise TwinError(f"the LQR design runs at {lqr.dt * 1e3:.3g} ms, the twin's control period is {dt * 1e3:.3g} ms")
    idx = RobotIndex.from_model(m).require_free_ball()
    d = upright_data(m, idx, tilt=(float(lqr.z_eq[2]), float(lqr.z_eq[3])))
    calib = dataclasses.replace(calibrate(m, d, idx), dt=dt)
    return TwinSetup(m, lqr, calib, com_in_torso(m, d, idx), dt)


class _Noise:
    """Draws noise and keeps per-signal sums to report the realised standard deviations."""

    def __init__(self, rng: np.random.Generator):
        self.rng = rng
        self.sq: dict[str, float] = collections.defaultdict(float)
        self.n: dict[str, int] = collections.defaultdict(int)

    def __call__(self, name: str, std: float, size: int) -> np.ndarray:
        if std <= 0:
            return np.zeros(size)
        x = self.rng.normal(0.0, std, size)
        self.sq[name] += float(x @ x)
        self.n[name] += size
        return x

    def realised(self) -> dict[str, float]:
        return {k: math.sqrt(self.sq[k] / self.n[k]) for k in sorted(self.n) if self.n[k]}


def run_twin(
    params: RobotParams | None = None,
    effects: ConcealedEffects | None = None,
    script: BalanceScript | None = None,
    rate_hz: float = 100.0,
    jitter: float = 0.0,
    timestep: float = TWIN_TIMESTEP,
    seed: int = 0,
    noise: SensorNoise = SensorNoise(),
    localisation: bool = True,
    *,
    accelerometer: bool = True,
    motor_model: str = "rs05",
    out: str | Path | None = None,
    extra_meta: dict[str, Any] | None = None,
    probe: Callable[[mujoco.MjModel, mujoco.MjData], None] | None = None,
    setup: TwinSetup | None = None,
    stop: Callable[[], bool] | None = None,
    progress: Callable[[float, float], None] | None = None,
):
    """Balance the concealed twin through ``script`` with the nominal LQR and record it (see the module docstring).

    Returns a ``robot_sysid.recording.files.RobotRecording``; ``meta`` holds the run's set-up (``truth``, ``control``,
    ``sensors``, ``script``, ...) and ``run_end`` what was measured (realised noise, control periods, wall time).
    ``out``: an MCAP file written step by step through ``RobotMcapRecorder`` (flushed as it goes, so a killed
    run keeps its data; closed with the same ``run_end``). ``probe(m, d)`` is called after every physics step
    (tests: applied torques, the true orientation). ``setup``: a ``nominal_setup`` to reuse. ``stop()``
    returning True ends the run early (a signal; status ``interrupted``). ``progress(t, duration)`` is called
    once per simulated second. Raises TwinFallError when the robot falls (|roll| or |pitch| > 20 deg; the
    file, if any, is closed with status ``aborted`` and the fall), TwinError on bad arguments.
    """
    from robot_sysid.recording import RobotMcapRecorder, RobotRecording

    params = params or RobotParams()
    effects = effects or ConcealedEffects()
    script = script or BalanceScript(seed=seed)
    check_run_args(rate_hz, jitter, timestep)
    if not isinstance(noise, SensorNoise):
        raise TwinError(f"noise must be a SensorNoise (got {type(noise).__name__})")
    wall0 = time.perf_counter()
    setup = setup or nominal_setup(params, rate_hz)
    if abs(setup.control_dt - 1.0 / rate_hz) > 1e-9:
        raise TwinError(f"setup was made for {1 / setup.control_dt:g} Hz, the run asks for {rate_hz:g} Hz")
    quant = Quantiser.for_model(motor_model)

    mt = twin_model(params, effects, timestep)
    idx = RobotIndex.from_model(mt).require_free_ball()
    tilt0 = (float(setup.design.z_eq[2]), float(setup.design.z_eq[3]))
    d = upright_data(mt, idx, tilt=tilt0)
    ss = np.random.SeedSequence([int(seed), 0x7719])
    noise_rng, jitter_rng = (np.random.default_rng(s) for s in ss.spawn(2))
    draw = _Noise(noise_rng)

    ramp = {} if script.yaw_accel is None else {"yaw_accel_max": float(script.yaw_accel)}
    controller = LQRController.from_design(setup.design, **ramp)
    calib = setup.calib
    controller.reset(_trial_spec(seed, tilt0, noise, script, rate_hz), calib)
    lo, hi = calib.wheel_ctrlrange[:, 0], calib.wheel_ctrlrange[:, 1]
    R_tilt = effects.imu_rotation
    bias = np.asarray(effects.gyro_bias, float)
    wa = list(idx.wheel_actuators)
    acc_adr = _sensor_adr(mt, N.SENSOR_ACC) if accelerometer else 0
    wq = [int(mt.jnt_qposadr[j]) for j in idx.wheel_joints]
    wd = list(idx.wheel_dofs)
    arm_names = [mujoco.mj_id2name(mt, mujoco.mjtObj.mjOBJ_JOINT, j) for j in idx.arm_joints]
    unwrap = [AngleUnwrapper(quant.angle_max) for _ in wq]
    lat = effects.latency_steps(timestep)
    queue: collections.deque[tuple[int, np.ndarray]] = collections.deque()
    applied = np.zeros(len(wa))
    period = 1.0 / rate_hz
    meta = {
        "schema": SCHEMA,
        "source": "emulated robot twin (rl.twin)",
        "emulated": True,
        "experiment": "balance",
        "truth": effects.truth(mt),
        "controller": {
            "name": "lqr",
            "task": "velocity",
            "designed_on": "the nominal model (model_gen.build_robot_spec of the same RobotParams), no latency",
            "design_timestep_s": float(setup.nominal.opt.timestep),
            "control_dt_s": float(setup.control_dt),
            "tilt_ref_rad": list(tilt0),
            "torque_limit_Nm": float(controller.torque_limit),
        },
        "params": params.to_json(),
        "script": script.to_json(),
        "physics_timestep_s": float(timestep),
        "control": {"rate_hz": float(rate_hz), "jitter_s": float(jitter), "period_s": period},
        "sensors": {
            "noise_std": noise.to_json(),
            "quantisation_step": quant.steps(),
            "motor_model": motor_model,
            "imu_frame": "the nominal imu site rotated by the concealed mounting tilt",
            "quat": "world from IMU frame (w, x, y, z), rotation noise",
            "gyro": "IMU frame, noise + concealed bias",
            "q": "RobStride u16 angle field over +-angle_max, unwrapped",
            "qd": "wheel rate + noise, then the RobStride u16 velocity field",
            "tau_cmd": "torque sent (u16 torque field), before the actuation latency, clipped to the actuator range",
            "xy_vxy": "ball centre, world, noise" if localisation else "not recorded",
            "acc": "IMU frame, noise" if accelerometer else "not recorded",
            "arms": "head and arm joint angles, true",
        },
        "wheels": list(N.WHEEL_JOINTS),
        "seed": int(seed),
        **(extra_meta or {}),
    }
    recorder = RobotMcapRecorder(out, meta) if out is not None else None

    cols: dict[str, list] = collections.defaultdict(list)
    prev = np.zeros(len(wa))
    i = 0  # physics steps done
    fallen: dict[str, Any] | None = None
    stopped = False
    steps_per: list[int] = []
    next_progress = 1.0
    try:
        while float(d.time) <= script.duration + 1e-9:
            t = float(d.time)
            if stop is not None and stop():
                stopped = True
                break
            if progress is not None and t >= next_progress:
                progress(t, script.duration)
                next_progress += 1.0
            # -- sample the sensors (the state at d.time: mj_forward ran after the last physics step)
            Rs = d.site_xmat[idx.site_imu].reshape(3, 3)
            quat = quat_from_mat(Rs @ R_tilt @ small_rotation(draw("quat", noise.quat, 3)))
            if cols["quat"] and float(np.dot(quat, cols["quat"][-1])) < 0:
                quat = -quat  # the same rotation, continuous sign
            gyro = R_tilt.T @ idx.sensor(d, N.SENSOR_GYRO) + bias + draw("gyro", noise.gyro, 3)
            q = np.array([u(quant.angle(float(d.qpos[a]))) for u, a in zip(unwrap, wq)])
            qd = np.array([quant.velocity(float(d.qvel[a]) + x) for a, x in zip(wd, draw("qd", noise.qd, len(wd)))])
            cmd = script.command(t)
            obs = Observation(
                t=t,
                gyro=gyro,
                imu_quat=quat,
                v_B=idx.sensor(d, N.SENSOR_B_VEL) + draw("v_B", noise.v_B, 3),
                p_iphone=idx.sensor(d, N.SENSOR_IPHONE_POS) + draw("p_iphone", noise.p_iphone, 3),
                com_B=setup.com_B.copy(),
                command=cmd,
                goal=np.zeros(3),
                prev_action=prev.copy(),
            )
            u_raw = np.clip(np.asarray(controller.act(obs), float).reshape(len(wa)), lo, hi)
            u = np.array([quant.torque(float(x)) for x in u_raw])
            prev = u
            row = {"t": t, "tau_cmd": u, "q": q, "qd": qd, "gyro": gyro, "quat": quat, "cmd_vel": cmd}
            if accelerometer:
                row["acc"] = R_tilt.T @ d.sensordata[acc_adr : acc_adr + 3] + draw("acc", noise.acc, 3)
            if localisation:
                row["xy"] = d.xpos[idx.ball][:2] + draw("xy", noise.xy, 2)
                row["vxy"] = d.qvel[idx.ball_dadr : idx.ball_dadr + 2] + draw("vxy", noise.vxy, 2)
            arms = {name: float(d.qpos[a]) for name, a in zip(arm_names, idx.arm_qadr)}
            for key, v in row.items():
                cols[key].append(np.array(v, float) if key != "t" else v)
            for name, v in arms.items():
                cols["arm_" + name].append(v)
            if recorder is not None:
                opt = {key: row[key] for key in row if key not in _STEP_POSITIONAL}
                recorder.step(t, u, q, qd, gyro, arms=arms, **opt)
            queue.append((i + lat, u))
            # -- the period until the next sample, in whole physics steps
            dt_k = period + jitter * float(np.clip(jitter_rng.standard_normal(), -3.0, 3.0)) if jitter > 0 else period
            n = max(1, int(round(dt_k / timestep)))
            steps_per.append(n)
            for _ in range(n):
                while queue and queue[0][0] <= i:
                    applied = queue.popleft()[1]
                d.ctrl[wa] = applied
                _external(d, idx, effects, script)
                mujoco.mj_step(mt, d)
                i += 1
                d.time = i * timestep  # the clock of whole physics steps, without accumulated rounding
                if probe is not None:
                    probe(mt, d)
            mujoco.mj_forward(mt, d)
            roll, pitch, _ = euler_zyx(d.xmat[idx.torso].reshape(3, 3))
            if not np.isfinite(d.qpos).all() or abs(roll) > TILT_LIMIT or abs(pitch) > TILT_LIMIT:
                fallen = {
                    "t_s": float(d.time),
                    "roll_rad": float(roll),
                    "pitch_rad": float(pitch),
                    "limit_rad": TILT_LIMIT,
                    "segment": script.at(float(d.time)).to_json(),
                }
                break
    except BaseException as exc:
        if recorder is not None:
            status = "interrupted" if isinstance(exc, KeyboardInterrupt) else "error"
            recorder.close({"status": status, "message": f"{type(exc).__name__}: {exc}"[:500]})
        raise

    arr = {key: np.asarray(v, float) for key, v in cols.items()}
    n_rec = len(cols["t"])
    periods = np.diff(arr["t"]) if n_rec > 1 else np.zeros(1)
    status = "aborted" if fallen is not None else "interrupted" if stopped else "complete"
    run_end: dict[str, Any] = {
        "status": status,
        "steps": n_rec,
        "measured": {
            "noise_std": draw.realised(),
            "period_mean_s": float(periods.mean()),
            "period_std_s": float(periods.std()),
            "period_min_s": float(periods.min()),
            "period_max_s": float(periods.max()),
            "physics_steps_per_period": _counts(steps_per),
            "duration_s": float(arr["t"][-1]) if n_rec else 0.0,
            "wall_s": time.perf_counter() - wall0,
        },
    }
    if fallen is not None:
        run_end["fallen"] = fallen
        run_end["message"] = _fall_message(fallen, effects)
    if stopped:
        run_end["message"] = "stop requested"
    if recorder is not None:
        recorder.close(run_end)
    rec = RobotRecording(
        t=arr["t"],
        tau_cmd=arr["tau_cmd"].reshape(n_rec, len(wa)),
        q=arr["q"].reshape(n_rec, len(wa)),
        qd=arr["qd"].reshape(n_rec, len(wa)),
        gyro=arr["gyro"].reshape(n_rec, 3),
        quat=arr["quat"].reshape(n_rec, 4),
        acc=arr["acc"].reshape(n_rec, 3) if accelerometer else None,
        xy=arr["xy"].reshape(n_rec, 2) if localisation else None,
        vxy=arr["vxy"].reshape(n_rec, 2) if localisation else None,
        cmd_vel=arr["cmd_vel"].reshape(n_rec, 3),
        arms={name: arr.get("arm_" + name, np.zeros(0)) for name in arm_names} or None,
        meta={**meta, "run_end": run_end, **({"fallen": fallen} if fallen is not None else {})},
        source=str(out) if out is not None else "<rl.twin>",
    )
    if fallen is not None:
        raise TwinFallError(run_end["message"], rec)
    return rec


def _fall_message(fallen: dict[str, Any], effects: ConcealedEffects) -> str:
    return (
        f"the twin fell at t = {fallen['t_s']:.2f} s (roll {math.degrees(fallen['roll_rad']):.1f}, pitch "
        f"{math.degrees(fallen['pitch_rad']):.1f} deg, during '{fallen['segment']['kind']}') with concealed "
        f"{', '.join(effects.active()) or 'nothing'}; a recording of a fallen robot is not useful"
    )


def _trial_spec(seed: int, tilt0: tuple[float, float], noise: SensorNoise, script: BalanceScript, rate_hz: float):
    """The velocity-task trial the LQR is reset with (it reads the task; the commands come from the script)."""
    return TrialSpec(
        task="velocity",
        level=1,
        trial=0,
        seed=int(seed),
        command=(0.0, 0.0, 0.0),
        goal=(0.0, 0.0, 0.0),
        yaw=0.0,
        roll=tilt0[0],
        pitch=tilt0[1],
        xy=(0.0, 0.0),
        v=(0.0, 0.0),
        w=(0.0, 0.0, 0.0),
        arm_targets=None,
        torsion=None,
        gyro_noise=noise.gyro,
        horizon=int(math.ceil(script.duration * rate_hz)),
        velocity_reset="rest",
    )


_STEP_POSITIONAL = ("t", "tau_cmd", "q", "qd", "gyro")


def _sensor_adr(m: mujoco.MjModel, name: str) -> int:
    i = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_SENSOR, name)
    if i < 0:
        raise TwinError(f"the twin model has no sensor '{name}'")
    return int(m.sensor_adr[i])


def _counts(xs: list[int]) -> dict[str, int]:
    c = collections.Counter(xs)
    return {str(k): int(v) for k, v in sorted(c.items())}


def _external(d: mujoco.MjData, idx: RobotIndex, e: ConcealedEffects, script: BalanceScript) -> None:
    """The script's push and the concealed periodic torque on the torso (``xfrc_applied``, world frame, at its CoM)."""
    t = float(d.time)
    d.xfrc_applied[idx.torso, 0:3] = script.force(t)
    d.xfrc_applied[idx.torso, 3:6] = e.disturbance_torque(t, d.xmat[idx.torso].reshape(3, 3))


def check_run_args(rate_hz: float, jitter: float = 0.0, timestep: float = TWIN_TIMESTEP) -> None:
    """TwinError (one line) for a control rate, period jitter [s] or physics step [s] the twin cannot run."""
    for name, v in (("rate_hz", rate_hz), ("jitter", jitter), ("timestep", timestep)):
        if not isinstance(v, (int, float)) or not math.isfinite(v):
            raise TwinError(f"{name}={v!r} must be a finite number")
    if not 1e-4 <= timestep <= 0.005:
        raise TwinError(f"timestep {timestep:g} s outside 0.0001..0.005 s")
    if not 10.0 <= rate_hz <= 1000.0:
        raise TwinError(f"control rate {rate_hz:g} Hz outside 10..1000 Hz")
    if 1.0 / rate_hz < timestep * (1 - 1e-9):
        raise TwinError(f"control period {1e3 / rate_hz:g} ms is shorter than the physics step {timestep * 1e3:g} ms")
    if not 0.0 <= jitter <= 0.3 / rate_hz:
        raise TwinError(f"jitter {jitter:g} s outside 0..{0.3 / rate_hz:g} s (30 % of the control period)")


def tilt_between(q_a: np.ndarray, q_b: np.ndarray) -> float:
    """Angle [rad] of the rotation between two orientations (w, x, y, z)."""
    c = abs(float(np.dot(q_a, q_b)) / (np.linalg.norm(q_a) * np.linalg.norm(q_b)))
    return 2.0 * math.acos(min(1.0, c))
