"""The twin's closed loop: the project's LQR (designed on the nominal model) balances the concealed twin
through a command script, its sensors sampled like the real robot's, into a ``RobotRecording``.

Physics at ``timestep`` (0.001 s by default, not the generator's 0.002 s; a concealed ``effects.timestep``
replaces it); control at ``rate_hz``,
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
from model_gen.rotations import euler_zyx, mat_from_rotation_vector, quat_from_mat
from model_gen.state import upright_data
from rl.benchmark.trials import calibrate
from rl.control.linearize import linearize
from rl.control.lqr import LQRController, LQRDesign, design, design_model
from rl.tasks import TILT_LIMIT, Observation, TrialSpec, physics_steps
from rl.twin.effects import TWIN_TIMESTEP, ConcealedEffects, twin_model
from rl.twin.script import BalanceScript
from sysid.can.protocol import AngleUnwrapper, float_to_u16, scale_for, u16_to_float, wrap_angle
from tribology.errors import BallbotError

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


@dataclass(frozen=True)
class TwinRunOptions:
    """How the twin is run and sampled (SI units); checked on construction (TwinError).

    rate_hz: control rate [Hz]; jitter: standard deviation of the control period [s]; timestep: the
    twin's physics step [s]; seed: of the sensor noise, the period jitter and the default script;
    noise: the sensors' noise; localisation: record the ball centre (``xy``, ``vxy``); accelerometer:
    record ``acc``; motor_model: the RobStride model whose u16 fields the wheel signals pass through.
    """

    rate_hz: float = 100.0
    jitter: float = 0.0
    timestep: float = TWIN_TIMESTEP
    seed: int = 0
    noise: SensorNoise = SensorNoise()
    localisation: bool = True
    accelerometer: bool = True
    motor_model: str = "rs05"

    def __post_init__(self) -> None:
        check_run_args(self.rate_hz, self.jitter, self.timestep)
        if not isinstance(self.noise, SensorNoise):
            raise TwinError(f"noise must be a SensorNoise (got {type(self.noise).__name__})")


def run_twin(
    params: RobotParams | None = None,
    effects: ConcealedEffects | None = None,
    script: BalanceScript | None = None,
    options: TwinRunOptions = TwinRunOptions(),
    *,
    out: str | Path | None = None,
    extra_meta: dict[str, Any] | None = None,
    probe: Callable[[mujoco.MjModel, mujoco.MjData], None] | None = None,
    setup: TwinSetup | None = None,
    stop: Callable[[], bool] | None = None,
    progress: Callable[[float, float], None] | None = None,
):
    """Balance the concealed twin through ``script`` with the nominal LQR and record it (see the module docstring).

    Returns a ``robot_sysid.recording.RobotRecording``; ``meta`` holds the run's set-up (``truth``, ``control``,
    ``sensors``, ``script``, ...) and ``run_end`` what was measured (realised noise, control periods, wall time).
    ``options``: rate, jitter, physics step, seed, sensors (:class:`TwinRunOptions`); the script defaults to
    ``BalanceScript(seed=options.seed)``. ``out``: an MCAP file written step by step through
    ``RobotMcapRecorder`` (flushed as it goes, so a killed run keeps its data; closed with the same ``run_end``).
    ``extra_meta`` is added to the recording's metadata. ``probe(m, d)`` is called after every physics step
    (tests: applied torques, the true orientation). ``setup``: a ``nominal_setup`` to reuse. ``stop()``
    returning True ends the run early (a signal; status ``interrupted``). ``progress(t, duration)`` is called
    once per simulated second. Raises TwinFallError when the robot falls (|roll| or |pitch| > 20 deg; the
    file, if any, is closed with status ``aborted`` and the fall), TwinError on bad arguments.
    """
    from robot_sysid.recording import RobotMcapRecorder, RobotRecording

    if not isinstance(options, TwinRunOptions):
        raise TwinError(f"options must be a TwinRunOptions (got {type(options).__name__})")
    params = params or RobotParams()
    effects = effects or ConcealedEffects()
    if effects.timestep is not None:  # a structural twin integrated at its own physics step
        try:
            options = dataclasses.replace(options, timestep=effects.timestep)
        except TwinError as exc:
            raise TwinError(f"the concealed timestep: {exc}") from None
    script = script or BalanceScript(seed=options.seed)
    wall0 = time.perf_counter()
    setup = setup or nominal_setup(params, options.rate_hz)
    if abs(setup.control_dt - 1.0 / options.rate_hz) > 1e-9:
        raise TwinError(f"setup was made for {1 / setup.control_dt:g} Hz, the run asks for {options.rate_hz:g} Hz")
    loop = _TwinLoop(params, effects, script, options, setup)
    meta = {**_run_meta(loop), **(extra_meta or {})}
    recorder = RobotMcapRecorder(out, meta) if out is not None else None
    try:
        loop.run(recorder, probe, stop, progress)
    except BaseException as exc:
        if recorder is not None:
            status = "interrupted" if isinstance(exc, KeyboardInterrupt) else "error"
            recorder.close({"status": status, "message": f"{type(exc).__name__}: {exc}"[:500]})
        raise
    run_end = loop.run_end(wall0)
    if recorder is not None:
        recorder.close(run_end)
    rec = RobotRecording(
        **loop.columns(),
        meta={**meta, "run_end": run_end, **({"fallen": loop.fallen} if loop.fallen is not None else {})},
        source=str(out) if out is not None else "<rl.twin>",
    )
    if loop.fallen is not None:
        raise TwinFallError(run_end["message"], rec)
    return rec


class _TwinLoop:
    """The closed loop of one run: the twin model and its data, the controller, the sensor models, the queue of
    commands on their way to the motors (``effects.latency``) and the recorded columns."""

    def __init__(
        self,
        params: RobotParams,
        effects: ConcealedEffects,
        script: BalanceScript,
        options: TwinRunOptions,
        setup: TwinSetup,
    ):
        self.params, self.effects, self.script, self.options, self.setup = params, effects, script, options, setup
        self.quant = Quantiser.for_model(options.motor_model)
        self.m = twin_model(params, effects, options.timestep)
        self.idx = idx = RobotIndex.from_model(self.m).require_free_ball()
        self.tilt0 = (float(setup.design.z_eq[2]), float(setup.design.z_eq[3]))
        self.d = upright_data(self.m, idx, tilt=self.tilt0)
        ss = np.random.SeedSequence([int(options.seed), 0x7719])
        noise_rng, self.jitter_rng = (np.random.default_rng(s) for s in ss.spawn(2))
        self.draw = _Noise(noise_rng)
        ramp = {} if script.yaw_accel is None else {"yaw_accel_max": float(script.yaw_accel)}
        self.controller = LQRController.from_design(setup.design, **ramp)
        self.controller.reset(
            _trial_spec(options.seed, self.tilt0, options.noise, script, options.rate_hz), setup.calib
        )
        self.lo, self.hi = setup.calib.wheel_ctrlrange[:, 0], setup.calib.wheel_ctrlrange[:, 1]
        self.R_tilt = effects.imu_rotation
        self.bias = np.asarray(effects.gyro_bias, float)
        self.wa = list(idx.wheel_actuators)
        self.acc_adr = _sensor_adr(self.m, N.SENSOR_ACC) if options.accelerometer else 0
        self.wq = [int(self.m.jnt_qposadr[j]) for j in idx.wheel_joints]
        self.wd = list(idx.wheel_dofs)
        self.arm_names = [mujoco.mj_id2name(self.m, mujoco.mjtObj.mjOBJ_JOINT, j) for j in idx.arm_joints]
        self.unwrap = [AngleUnwrapper(self.quant.angle_max) for _ in self.wq]
        self.lat = effects.latency_steps(options.timestep)
        self.queue: collections.deque[tuple[int, np.ndarray]] = collections.deque()
        self.applied = np.zeros(len(self.wa))
        self.prev = np.zeros(len(self.wa))
        self.cols: dict[str, list] = collections.defaultdict(list)
        self.i = 0  # physics steps done
        self.steps_per: list[int] = []
        self.fallen: dict[str, Any] | None = None
        self.stopped = False

    def run(
        self,
        recorder: Any,
        probe: Callable[[mujoco.MjModel, mujoco.MjData], None] | None,
        stop: Callable[[], bool] | None,
        progress: Callable[[float, float], None] | None,
    ) -> None:
        """Control steps until the script ends, ``stop()`` holds or the twin falls (``self.fallen``)."""
        next_progress = 1.0
        while float(self.d.time) <= self.script.duration + 1e-9:
            t = float(self.d.time)
            if stop is not None and stop():
                self.stopped = True
                break
            if progress is not None and t >= next_progress:
                progress(t, self.script.duration)
                next_progress += 1.0
            row, arms = self._control_step(t)
            if recorder is not None:
                opt = {key: row[key] for key in row if key not in _STEP_POSITIONAL}
                recorder.step(t, row["tau_cmd"], row["q"], row["qd"], row["gyro"], arms=arms, **opt)
            self.queue.append((self.i + self.lat, row["tau_cmd"]))
            self._advance(self._period_steps(), probe)
            self.fallen = self._fall()
            if self.fallen is not None:
                break

    def _control_step(self, t: float) -> tuple[dict[str, Any], dict[str, float]]:
        """Sample the sensors at ``t`` (the state after the last mj_forward), run the controller, record the row;
        returns the row and the head and arm joint angles [rad]."""
        quat, gyro, q, qd = self._sense()
        cmd, u = self._command(t, quat, gyro)
        row = {"t": t, "tau_cmd": u, "q": q, "qd": qd, "gyro": gyro, "quat": quat, "cmd_vel": cmd}
        d, idx, noise = self.d, self.idx, self.options.noise
        if self.options.accelerometer:
            row["acc"] = self.R_tilt.T @ d.sensordata[self.acc_adr : self.acc_adr + 3] + self.draw("acc", noise.acc, 3)
        if self.options.localisation:
            row["xy"] = d.xpos[idx.ball][:2] + self.draw("xy", noise.xy, 2)
            row["vxy"] = d.qvel[idx.ball_dadr : idx.ball_dadr + 2] + self.draw("vxy", noise.vxy, 2)
        arms = {name: float(d.qpos[a]) for name, a in zip(self.arm_names, idx.arm_qadr)}
        for key, v in row.items():
            self.cols[key].append(np.array(v, float) if key != "t" else v)
        for name, v in arms.items():
            self.cols["arm_" + name].append(v)
        return row, arms

    def _sense(self) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """The IMU orientation (w x y z, continuous sign) and rate [rad/s] in the tilted IMU frame, the wheel angles
        [rad] and rates [rad/s] through the motor's u16 fields."""
        d, idx, noise = self.d, self.idx, self.options.noise
        Rs = d.site_xmat[idx.site_imu].reshape(3, 3)
        quat = quat_from_mat(Rs @ self.R_tilt @ mat_from_rotation_vector(self.draw("quat", noise.quat, 3)))
        if self.cols["quat"] and float(np.dot(quat, self.cols["quat"][-1])) < 0:
            quat = -quat  # the same rotation, continuous sign
        gyro = self.R_tilt.T @ idx.sensor(d, N.SENSOR_GYRO) + self.bias + self.draw("gyro", noise.gyro, 3)
        q = np.array([u(self.quant.angle(float(d.qpos[a]))) for u, a in zip(self.unwrap, self.wq)])
        rate_noise = self.draw("qd", noise.qd, len(self.wd))
        qd = np.array([self.quant.velocity(float(d.qvel[a]) + x) for a, x in zip(self.wd, rate_noise)])
        return quat, gyro, q, qd

    def _command(self, t: float, quat: np.ndarray, gyro: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """The script's command at ``t`` and the controller's wheel torques [N m] as sent (clipped, u16 field)."""
        d, idx, noise = self.d, self.idx, self.options.noise
        cmd = self.script.command(t)
        obs = Observation(
            t=t,
            gyro=gyro,
            imu_quat=quat,
            v_B=idx.sensor(d, N.SENSOR_B_VEL) + self.draw("v_B", noise.v_B, 3),
            p_iphone=idx.sensor(d, N.SENSOR_IPHONE_POS) + self.draw("p_iphone", noise.p_iphone, 3),
            com_B=self.setup.com_B.copy(),
            command=cmd,
            goal=np.zeros(3),
            prev_action=self.prev.copy(),
        )
        u_raw = np.clip(np.asarray(self.controller.act(obs), float).reshape(len(self.wa)), self.lo, self.hi)
        u = np.array([self.quant.torque(float(x)) for x in u_raw])
        self.prev = u
        return cmd, u

    def _period_steps(self) -> int:
        """The period until the next sample (1 / rate_hz with the jitter) in whole physics steps, at least one."""
        o = self.options
        period = 1.0 / o.rate_hz
        dt_k = (
            period + o.jitter * float(np.clip(self.jitter_rng.standard_normal(), -3.0, 3.0)) if o.jitter > 0 else period
        )
        n = max(1, int(round(dt_k / o.timestep)))
        self.steps_per.append(n)
        return n

    def _advance(self, n: int, probe: Callable[[mujoco.MjModel, mujoco.MjData], None] | None) -> None:
        """``n`` physics steps, each applying the commands whose latency has passed and the external forces."""
        d = self.d
        for _ in range(n):
            while self.queue and self.queue[0][0] <= self.i:
                self.applied = self.queue.popleft()[1]
            d.ctrl[self.wa] = self.applied
            _external(d, self.idx, self.effects, self.script)
            mujoco.mj_step(self.m, d)
            self.i += 1
            d.time = self.i * self.options.timestep  # the clock of whole physics steps, without accumulated rounding
            if probe is not None:
                probe(self.m, d)
        mujoco.mj_forward(self.m, d)

    def _fall(self) -> dict[str, Any] | None:
        """When the state is not finite or |roll| or |pitch| is beyond TILT_LIMIT: when and how; else None."""
        d = self.d
        roll, pitch, _ = euler_zyx(d.xmat[self.idx.torso].reshape(3, 3))
        if not np.isfinite(d.qpos).all() or abs(roll) > TILT_LIMIT or abs(pitch) > TILT_LIMIT:
            return {
                "t_s": float(d.time),
                "roll_rad": float(roll),
                "pitch_rad": float(pitch),
                "limit_rad": TILT_LIMIT,
                "segment": self.script.at(float(d.time)).to_json(),
            }
        return None

    def run_end(self, wall0: float) -> dict[str, Any]:
        """The run's end record: status, steps, realised noise and control periods [s], wall time since ``wall0``."""
        t = np.asarray(self.cols["t"], float)
        n_rec = len(self.cols["t"])
        periods = np.diff(t) if n_rec > 1 else np.zeros(1)
        status = "aborted" if self.fallen is not None else "interrupted" if self.stopped else "complete"
        run_end: dict[str, Any] = {
            "status": status,
            "steps": n_rec,
            "measured": {
                "noise_std": self.draw.realised(),
                "period_mean_s": float(periods.mean()),
                "period_std_s": float(periods.std()),
                "period_min_s": float(periods.min()),
                "period_max_s": float(periods.max()),
                "physics_steps_per_period": _counts(self.steps_per),
                "duration_s": float(t[-1]) if n_rec else 0.0,
                "wall_s": time.perf_counter() - wall0,
            },
        }
        if self.fallen is not None:
            run_end["fallen"] = self.fallen
            run_end["message"] = _fall_message(self.fallen, self.effects)
        if self.stopped:
            run_end["message"] = "stop requested"
        return run_end

    def columns(self) -> dict[str, Any]:
        """The recorded signals as arrays, one row per control step (``RobotRecording``'s fields)."""
        arr = {key: np.asarray(v, float) for key, v in self.cols.items()}
        n, nw = len(self.cols["t"]), len(self.wa)
        return {
            "t": arr["t"],
            "tau_cmd": arr["tau_cmd"].reshape(n, nw),
            "q": arr["q"].reshape(n, nw),
            "qd": arr["qd"].reshape(n, nw),
            "gyro": arr["gyro"].reshape(n, 3),
            "quat": arr["quat"].reshape(n, 4),
            "acc": arr["acc"].reshape(n, 3) if self.options.accelerometer else None,
            "xy": arr["xy"].reshape(n, 2) if self.options.localisation else None,
            "vxy": arr["vxy"].reshape(n, 2) if self.options.localisation else None,
            "cmd_vel": arr["cmd_vel"].reshape(n, 3),
            "arms": {name: arr.get("arm_" + name, np.zeros(0)) for name in self.arm_names} or None,
        }


def _run_meta(loop: _TwinLoop) -> dict[str, Any]:
    """The recording's set-up metadata: the concealed truth, the controller, the script, control and sensors."""
    o, quant, setup = loop.options, loop.quant, loop.setup
    return {
        "schema": SCHEMA,
        "source": "emulated robot twin (rl.twin)",
        "emulated": True,
        "experiment": "balance",
        "truth": loop.effects.truth(loop.m),
        "controller": {
            "name": "lqr",
            "task": "velocity",
            "designed_on": "the nominal model (model_gen.build_robot_spec of the same RobotParams), no latency",
            "design_timestep_s": float(setup.nominal.opt.timestep),
            "control_dt_s": float(setup.control_dt),
            "tilt_ref_rad": list(loop.tilt0),
            "torque_limit_Nm": float(loop.controller.torque_limit),
        },
        "params": loop.params.to_json(),
        "script": loop.script.to_json(),
        "physics_timestep_s": float(o.timestep),
        "control": {"rate_hz": float(o.rate_hz), "jitter_s": float(o.jitter), "period_s": 1.0 / o.rate_hz},
        "sensors": {
            "noise_std": o.noise.to_json(),
            "quantisation_step": quant.steps(),
            "motor_model": o.motor_model,
            "imu_frame": "the nominal imu site rotated by the concealed mounting tilt",
            "quat": "world from IMU frame (w, x, y, z), rotation noise",
            "gyro": "IMU frame, noise + concealed bias",
            "q": "RobStride u16 angle field over +-angle_max, unwrapped",
            "qd": "wheel rate + noise, then the RobStride u16 velocity field",
            "tau_cmd": "torque sent (u16 torque field), before the actuation latency, clipped to the actuator range",
            "xy_vxy": "ball centre, world, noise" if o.localisation else "not recorded",
            "acc": "IMU frame, noise" if o.accelerometer else "not recorded",
            "arms": "head and arm joint angles, true",
        },
        "wheels": list(N.WHEEL_JOINTS),
        "seed": int(o.seed),
    }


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
