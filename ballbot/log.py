"""``ballbot log``: run a torque experiment on RobStride motors over CAN (or emulated) into MCAP.

    ballbot log --interface socketcan --channel can0 --motors 1,2,3 --model rs05 \\
        --experiment ramp --ramp-rate 0.1 --peak 0.3 --out REC.mcap --i-understand-motors-will-move
    ballbot log --interface virtual --motors 1 --emulate-Dc 0.12 --out REC.mcap   # no hardware
    ballbot log --experiment balance --twin-effect latency=0.015 --duration 60 --out ROBOT.mcap  # robot twin
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from ballbot.paths import output_file
from sysid.errors import BallbotError

ACK_FLAG = "--i-understand-motors-will-move"


def add_arguments(p: argparse.ArgumentParser) -> None:
    from sysid.experiment.runner import EMULATED_WATCHDOG_S, INTERFACES, Limits

    d = Limits()
    g = p.add_argument_group("bus and motors")
    g.add_argument(
        "--interface",
        default="virtual",
        choices=INTERFACES,
        help="python-can interface (virtual = emulated motors, no hardware; default virtual)",
    )
    g.add_argument(
        "--channel", help="interface channel, e.g. can0, /dev/ttyACM0@1000000, PCAN_USBBUS1 (virtual: any name)"
    )
    g.add_argument("--bitrate", type=int, default=1_000_000, help="CAN bitrate for real interfaces (default 1000000)")
    g.add_argument("--motors", help="motor CAN ids, e.g. 1,2,3 or 1-3 (required for the motor experiments)")
    g.add_argument(
        "--model", default="rs05", choices=("rs05", "rs01"), help="motor model: selects the u16 scaling (default rs05)"
    )
    g.add_argument("--host-id", type=lambda s: int(s, 0), default=0xFD, help="host CAN id (default 0xFD)")
    g.add_argument("--set-zero", action="store_true", help="set the current position as zero before the run")
    g.add_argument(
        ACK_FLAG, dest="ack", action="store_true", help="required for any non-virtual interface: the motors will turn"
    )

    g = p.add_argument_group("experiment")
    g.add_argument(
        "--experiment",
        default="ramp",
        choices=("ramp", "hold", "chirp", "balance"),
        help="torque profile (default ramp), or balance: the emulated robot twin balancing through a command "
        "script (rl.twin)",
    )
    g.add_argument(
        "--rate",
        type=float,
        default=None,
        help="poll rate [Hz]: one command and one reply per motor per period (default 500); balance: the "
        "control rate (default 100)",
    )
    g.add_argument("--ramp-rate", type=float, help="ramp: torque slope [N m/s] (default 0.1)")
    g.add_argument("--peak", type=float, help="ramp: peak torque [N m] (default 0.2)")
    g.add_argument("--hold", type=float, help="ramp/hold: hold time at peak / each level [s]")
    g.add_argument("--rest", type=float, help="ramp/hold: rest at zero after each phase [s]")
    g.add_argument("--directions", choices=("pos", "neg", "both"), help="ramp: directions (default both)")
    g.add_argument("--cycles", type=int, help="ramp: repetitions (default 1)")
    g.add_argument("--lead", type=float, help="zero-torque lead-in [s] (default 0.5)")
    g.add_argument("--levels", help="hold: comma-separated torque levels [N m]")
    g.add_argument("--amplitude", type=float, help="chirp: amplitude [N m]")
    g.add_argument("--offset", type=float, help="chirp: offset [N m]")
    g.add_argument("--f0", type=float, help="chirp: start frequency [Hz]")
    g.add_argument("--f1", type=float, help="chirp: end frequency [Hz]")
    g.add_argument("--duration", type=float, help="chirp: sweep duration [s]; balance: run length [s] (default 60)")

    g = p.add_argument_group("safety limits")
    g.add_argument(
        "--max-torque", type=float, default=d.max_torque, help=f"hard torque limit [N m] (default {d.max_torque:g})"
    )
    g.add_argument(
        "--max-speed", type=float, default=d.max_speed, help=f"abort above this |qd| [rad/s] (default {d.max_speed:g})"
    )
    g.add_argument(
        "--max-temp",
        type=float,
        default=d.max_temp_c,
        help=f"abort above this temperature [degC] (default {d.max_temp_c:g})",
    )
    g.add_argument(
        "--watchdog",
        type=float,
        default=None,
        help=f"abort when a motor is silent this long [s] (default {d.watchdog_s:g}; "
        f"{EMULATED_WATCHDOG_S:g} on emulated motors, which share this process's CPU)",
    )

    g = p.add_argument_group("emulated motors (--interface virtual)")
    g.add_argument(
        "--emulate-effect",
        action="append",
        default=[],
        metavar="NAME",
        help="extra tribology effect on top of Coulomb + viscous + inertia (e.g. stribeck, cogging, "
        "latency, deadzone); repeatable",
    )
    g.add_argument("--emulate-J", type=float, help="emulated inertia [kg m^2]")
    g.add_argument("--emulate-Dc", type=float, help="emulated Coulomb friction [N m]")
    g.add_argument("--emulate-Dv", type=float, help="emulated viscous friction [N m s/rad]")
    g.add_argument(
        "--emulate-param",
        action="append",
        default=[],
        metavar="NAME=VALUE",
        help="any other parameter of the emulated model (repeatable)",
    )
    g.add_argument(
        "--emulate-fault",
        action="append",
        default=[],
        metavar="KIND@T[:VALUE][/MOTOR]",
        help="inject a fault: overtemp, encoder, drop (VALUE = duration s), latency (VALUE = delay s); repeatable",
    )
    g.add_argument("--emulate-seed", type=int, default=0, help="noise seed of the emulated sensors")
    g.add_argument("--emulate-qd-noise", type=float, help="velocity noise std [rad/s] (default 0.02)")

    g = p.add_argument_group("emulated robot twin (--experiment balance)")
    g.add_argument(
        "--emulate-robot",
        action="store_true",
        help="run the emulated robot twin (implied by --experiment balance; a real robot is out of scope)",
    )
    g.add_argument(
        "--twin-effect",
        action="append",
        default=[],
        metavar="NAME=VALUE",
        help="concealed physics of the twin, e.g. com_offset_x=0.02, latency=0.015, torsion_scale=5, "
        "imu_pitch_deg=1.5, wheel_torque_scale_1=0.8 (repeatable; names: rl.twin.EFFECT_OPTIONS)",
    )
    g.add_argument("--jitter", type=float, help="balance: std of the control period [s] (default 0)")
    g.add_argument("--seed", type=int, help="balance: seed of the command script and the sensor noise (default 0)")
    g.add_argument(
        "--script",
        default=None,
        help="balance: the command script, mixed (velocity steps, turns, pushes; default) or spin (short hard "
        "turns, to test the floor's torsional friction)",
    )
    g.add_argument(
        "--robot-config",
        metavar="FILE",
        help="balance: robot description (TOML or JSON, e.g. data/robots/small_ballbot.toml) instead of asRoBallet",
    )

    g = p.add_argument_group("output")
    g.add_argument("--out", help="MCAP file to write (required unless --dry-run)")
    g.add_argument("--force", action="store_true", help="overwrite --out if it exists")
    g.add_argument("--note", default="", help="operator note stored in the recording metadata")
    g.add_argument("--dry-run", action="store_true", help="print the planned profile and limits; touch no bus")
    g.add_argument("--quiet", action="store_true", help="no live progress line")


def _experiment(args: argparse.Namespace):
    from sysid.experiment.profiles import make_experiment

    opts = {
        "rate": args.ramp_rate,
        "peak": args.peak,
        "hold": args.hold,
        "rest": args.rest,
        "directions": args.directions,
        "cycles": args.cycles,
        "lead": args.lead,
        "amplitude": args.amplitude,
        "offset": args.offset,
        "f0": args.f0,
        "f1": args.f1,
        "duration": args.duration,
    }
    if args.levels:
        try:
            opts["levels"] = tuple(float(x) for x in args.levels.split(","))
        except ValueError:
            raise BallbotError(f"bad --levels {args.levels!r}; expected numbers like 0.05,0.15,-0.05") from None
    try:
        return make_experiment(args.experiment, **opts)
    except (ValueError, TypeError) as exc:
        raise BallbotError(f"bad experiment options: {exc}") from None


def _emulator_config(args: argparse.Namespace):
    import tribology
    from sysid.can.emulator import EmulatorConfig, FaultInjection

    if args.emulate_effect:
        unknown = [e for e in args.emulate_effect if e not in tribology.EFFECT_NAMES]
        if unknown:
            raise BallbotError(
                f"unknown --emulate-effect {', '.join(unknown)}; choose from {', '.join(tribology.EFFECT_NAMES)}"
            )
        try:
            rotor = tribology.ComposedModel([tribology.effect_by_name(e) for e in args.emulate_effect])
        except ValueError as exc:
            raise BallbotError(f"bad --emulate-effect: {exc}") from None
    else:
        rotor = tribology.CoulombViscous()
    values = {"J": args.emulate_J, "Dc": args.emulate_Dc, "Dv": args.emulate_Dv}
    overrides = {k: v for k, v in values.items() if v is not None and k in rotor.parameter_names()}
    for item in args.emulate_param:
        name, sep, value = item.partition("=")
        try:
            overrides[name.strip()] = float(value)
        except ValueError:
            sep = ""
        if not sep:
            raise BallbotError(f"bad --emulate-param {item!r}; expected NAME=VALUE")
    try:
        params = rotor.nominal(**overrides)
        faults = tuple(FaultInjection.parse(f) for f in args.emulate_fault)
    except (KeyError, ValueError) as exc:
        raise BallbotError(f"bad emulator option: {exc.args[0] if exc.args else exc}") from None
    kwargs = {}
    if args.emulate_qd_noise is not None:
        kwargs["qd_noise"] = args.emulate_qd_noise
    return EmulatorConfig(
        motor_model=args.model,
        rotor=rotor,
        params=params,
        faults=faults,
        seed=args.emulate_seed,
        host_id=args.host_id,
        **kwargs,
    )


class _Progress:
    """Live progress line on stderr: carriage-return updates on a terminal, a line every 2 s otherwise."""

    def __init__(self) -> None:
        self.tty = sys.stderr.isatty()
        self.next_line = 0.0

    def __call__(self, s: dict) -> None:
        text = (
            f"elapsed {s['elapsed']:6.1f}/{s['duration']:.1f} s  frames/s {s['frames_per_s']:6.0f}  "
            f"drops {s['drops']}  max|qd| {s['max_abs_qd']:.2f} rad/s"
        )
        if self.tty:
            sys.stderr.write("\r" + text)
            sys.stderr.flush()
        elif s["elapsed"] >= self.next_line:
            sys.stderr.write(text + "\n")
            self.next_line = s["elapsed"] + 2.0

    def end(self) -> None:
        if self.tty:
            sys.stderr.write("\n")


def run(args: argparse.Namespace) -> int:
    from sysid.can.protocol import scale_for
    from sysid.experiment.runner import EMULATED_WATCHDOG_S, Limits, Runner, describe_profile, open_bus, parse_motors

    if args.experiment == "balance":
        return _run_balance(args)
    twin = [o for o in _TWIN_ONLY if getattr(args, o.lstrip("-").replace("-", "_")) not in (None, False, [])]
    if twin:
        raise BallbotError(f"{', '.join(twin)} appl{'ies' if len(twin) == 1 else 'y'} only to --experiment balance")
    if not args.motors:
        raise BallbotError(f"--motors is required for --experiment {args.experiment} (e.g. --motors 1,2,3)")
    if args.rate is None:
        args.rate = 500.0
    motors = parse_motors(args.motors)
    experiment = _experiment(args)
    if not 1.0 <= args.rate <= 2000.0:
        raise BallbotError(f"--rate {args.rate:g} Hz outside 1..2000 Hz")
    emulated = args.interface == "virtual"
    if args.watchdog is None:
        args.watchdog = EMULATED_WATCHDOG_S if emulated else Limits.watchdog_s
    limits = Limits(args.max_torque, args.max_speed, args.max_temp, args.watchdog)
    limits.check(scale_for(args.model))
    profile = experiment.profile(args.rate)
    if not emulated and (
        args.emulate_fault
        or args.emulate_param
        or any(v is not None for v in (args.emulate_J, args.emulate_Dc, args.emulate_Dv))
    ):
        raise BallbotError("--emulate-* options apply only to --interface virtual")
    config = _emulator_config(args) if emulated else None
    if config is not None:
        duration = len(profile) / args.rate
        late = [f for f in config.faults if f.at >= duration]
        if late:
            raise BallbotError(
                f"--emulate-fault {late[0].kind}@{late[0].at:g}: the experiment ends at {duration:.3g} s, "
                "so the fault would never be injected"
            )
        absent = sorted({f.motor for f in config.faults if f.motor is not None and f.motor not in motors})
        if absent:
            raise BallbotError(
                f"--emulate-fault names motor(s) {', '.join(map(str, absent))}, which --motors "
                f"{args.motors} does not run; the fault would never be injected"
            )
    if args.dry_run:
        print(describe_profile(profile, args.rate, motors, limits, experiment.describe()))
        if emulated:
            print(
                f"emulated motors: {config.rotor.name} {config.motor_params(motors[0])}, "
                f"faults: {', '.join(f'{f.kind}@{f.at:g}' for f in config.faults) or 'none'}"
            )
        print("dry run: no frames sent")
        return 0
    if not emulated and not args.ack:
        raise BallbotError(f"refusing to drive real motors on {args.interface} without {ACK_FLAG}")
    if not emulated and not args.channel:
        raise BallbotError(f"--channel is required for --interface {args.interface}")
    if not args.out:
        raise BallbotError("--out REC.mcap is required (or use --dry-run)")
    out = Path(args.out)
    if out.suffix.lower() != ".mcap":
        raise BallbotError(f"--out {out} should end in .mcap")
    output_file(args.out, "--out", overwrite=bool(args.force), keep_hint="pass --force to overwrite the recording")
    out.parent.mkdir(parents=True, exist_ok=True)  # as gen --out and fit --json do
    # Refuse a profile beyond the limit before opening anything.
    peak = float(abs(profile).max())
    if peak > limits.max_torque:
        raise BallbotError(f"the planned profile reaches {peak:g} N m, above --max-torque {limits.max_torque:g}")

    progress = None if args.quiet else _Progress()
    meta = {
        "interface": args.interface,
        "channel": args.channel,
        "emulated": emulated,
        "experiment": experiment.describe(),
        "note": args.note,
        "command_line": " ".join(sys.argv),
    }
    if emulated:
        from sysid.experiment.runner import run_emulated

        try:
            result = run_emulated(
                out,
                motors,
                experiment,
                args.rate,
                config,
                limits,
                args.note,
                progress,
                extra_metadata={"command_line": meta["command_line"]},
            )
        finally:
            if progress:
                progress.end()
    else:
        bus = open_bus(args.interface, args.channel, args.bitrate)
        try:
            runner = Runner(
                bus,
                motors,
                profile,
                rate_hz=args.rate,
                motor_model=args.model,
                limits=limits,
                host_id=args.host_id,
                set_zero=args.set_zero,
                progress=progress,
            )
            result = runner.run(out, meta)
        finally:
            bus.shutdown()
            if progress:
                progress.end()
    summary = (
        f"{len(motors)} motor(s) x {result.cycles} cycles ({result.duration_s:.1f} s) -> {out}: "
        f"{result.lost} lost, {result.drops} late, loop period p50 {result.period_p50_s * 1e3:.3f} ms "
        f"p99 {result.period_p99_s * 1e3:.3f} ms, max |qd| {result.max_abs_qd:.2f} rad/s"
    )
    if result.reason == "interrupted":
        sys.stderr.write(f"ballbot log: {result.message}; motors stopped, recording closed: {summary}\n")
        return 130
    print(f"recorded {summary}")
    return 0


# -- the emulated robot twin (--experiment balance) -----------------------------------------------------------
_TWIN_ONLY = ("--emulate-robot", "--twin-effect", "--jitter", "--seed", "--robot-config", "--script")
_MOTOR_ONLY = ("motors", "ramp_rate", "peak", "hold", "rest", "directions", "cycles", "lead", "levels")
_MOTOR_ONLY += ("amplitude", "offset", "f0", "f1", "emulate_J", "emulate_Dc", "emulate_Dv", "emulate_qd_noise")
_MOTOR_LISTS = ("emulate_effect", "emulate_param", "emulate_fault")


def _run_balance(args: argparse.Namespace) -> int:
    """The emulated robot twin balancing through its command script, written step by step to MCAP."""
    import math

    import numpy as np

    from model_gen.params import RobotParams
    from rl.twin import BalanceScript, TwinFallError, TwinRunOptions, check_run_args, parse_effects, run_twin
    from sysid.signals import StopSignals

    if args.interface != "virtual":
        raise BallbotError(
            f"--experiment balance runs the emulated robot twin only (--interface virtual); a real robot on "
            f"{args.interface} is out of scope"
        )
    given = [o for o in _MOTOR_ONLY if getattr(args, o) is not None] + [o for o in _MOTOR_LISTS if getattr(args, o)]
    if given:
        names = ", ".join("--" + o.replace("_", "-") for o in given)
        raise BallbotError(f"{names} appl{'ies' if len(given) == 1 else 'y'} to the motor experiments, not balance")
    effects = parse_effects(args.twin_effect)
    duration = 60.0 if args.duration is None else float(args.duration)
    rate = 100.0 if args.rate is None else float(args.rate)
    jitter = 0.0 if args.jitter is None else float(args.jitter)
    seed = 0 if args.seed is None else int(args.seed)
    if not (math.isfinite(duration) and 1.0 <= duration <= 3600.0):
        raise BallbotError(f"--duration {duration:g} s outside 1..3600 s")
    check_run_args(rate, jitter)
    script = BalanceScript.named(args.script or "mixed", seed=seed, duration=duration)
    params, config = RobotParams(), None
    if args.robot_config:
        from model_gen.robot_config import read_robot_config

        config = read_robot_config(args.robot_config)
        params = config.params
    if args.dry_run:
        print(
            f"balance twin: {duration:g} s at {rate:g} Hz (jitter {jitter:g} s), seed {seed}, robot "
            f"{(config.name or config.path) if config else 'asRoBallet'}; concealed: "
            f"{', '.join(effects.active()) or 'nothing'}"
        )
        for seg in script.segments():
            extra = f" force {[round(f, 1) for f in seg.force[:2]]} N" if seg.kind == "push" else ""
            print(f"  {seg.t0:6.2f}-{seg.t1:6.2f} s  {seg.kind:7s} cmd {[round(c, 3) for c in seg.cmd]}{extra}")
        print("dry run: nothing simulated")
        return 0
    if not args.out:
        raise BallbotError("--out ROBOT.mcap is required (or use --dry-run)")
    out = Path(args.out)
    if out.suffix.lower() != ".mcap":
        raise BallbotError(f"--out {out} should end in .mcap")
    output_file(args.out, "--out", overwrite=bool(args.force), keep_hint="pass --force to overwrite the recording")
    out.parent.mkdir(parents=True, exist_ok=True)
    extra = {"note": args.note, "command_line": " ".join(sys.argv)}
    if config is not None:
        extra["robot_config"] = {k: v for k, v in config.provenance().items() if k != "contents"}
    progress = None if args.quiet else _TwinProgress()
    try:
        with StopSignals() as signals:
            rec = run_twin(
                params,
                effects,
                script,
                TwinRunOptions(rate_hz=rate, jitter=jitter, seed=seed),
                out=out,
                extra_meta=extra,
                stop=lambda: signals.signum is not None,
                progress=progress,
            )
    except TwinFallError as exc:
        raise TwinFallError(f"{exc} ({out} closed with status 'aborted')") from None
    finally:
        if progress:
            progress.end()
    end = rec.meta["run_end"]
    tilt = float(np.degrees(np.abs(rec.rpy()[:, :2] - rec.rpy()[0, :2]).max())) if rec.n else 0.0
    summary = (
        f"balance twin {rec.duration:.1f} s at {rate:g} Hz ({rec.n} steps) -> {out}: concealed "
        f"{', '.join(effects.active()) or 'nothing'}; max IMU tilt change {tilt:.1f} deg, wall "
        f"{end['measured']['wall_s']:.1f} s"
    )
    if end["status"] == "interrupted":
        sys.stderr.write(f"ballbot log: stopped by a signal; recording closed: {summary}\n")
        return 130
    print(f"recorded {summary}")
    return 0


class _TwinProgress:
    """Simulated time on stderr: carriage-return updates on a terminal, a line every 10 simulated s otherwise."""

    def __init__(self) -> None:
        self.tty = sys.stderr.isatty()

    def __call__(self, t: float, duration: float) -> None:
        if self.tty:
            sys.stderr.write(f"\rsimulated {t:6.1f}/{duration:.1f} s")
            sys.stderr.flush()
        elif int(round(t)) % 10 == 0:
            sys.stderr.write(f"simulated {t:6.1f}/{duration:.1f} s\n")

    def end(self) -> None:
        if self.tty:
            sys.stderr.write("\n")
