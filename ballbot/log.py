"""``ballbot log``: run a torque experiment on RobStride motors over CAN (or emulated) into MCAP.

    ballbot log --interface socketcan --channel can0 --motors 1,2,3 --model rs05 \\
        --experiment ramp --ramp-rate 0.1 --peak 0.3 --out REC.mcap --i-understand-motors-will-move
    ballbot log --interface virtual --motors 1 --emulate-Dc 0.12 --out REC.mcap   # no hardware
    ballbot log --experiment balance --twin-effect latency=0.015 --duration 60 --out ROBOT.mcap  # robot twin

The motor experiments run through ``sysid.experiment.session``, the balance twin through ``rl.twin.balance_log``.
"""

from __future__ import annotations

import argparse
import dataclasses
import sys
from typing import Any

from ballbot.paths import new_recording
from tribology.errors import BallbotError


def add_arguments(p: argparse.ArgumentParser) -> None:
    _bus_arguments(p.add_argument_group("bus and motors"))
    _experiment_arguments(p.add_argument_group("experiment"))
    _safety_arguments(p.add_argument_group("safety limits"))
    _emulator_arguments(p.add_argument_group("emulated motors (--interface virtual)"))
    _twin_arguments(p.add_argument_group("emulated robot twin (--experiment balance)"))
    g = p.add_argument_group("output")
    g.add_argument("--out", help="MCAP file to write (required unless --dry-run)")
    g.add_argument("--force", action="store_true", help="overwrite --out if it exists")
    g.add_argument("--note", default="", help="operator note stored in the recording metadata")
    g.add_argument("--dry-run", action="store_true", help="print the planned profile and limits; touch no bus")
    g.add_argument("--quiet", action="store_true", help="no live progress line")


def _repeatable(g: argparse._ArgumentGroup, flag: str, metavar: str, text: str) -> None:
    g.add_argument(flag, action="append", default=[], metavar=metavar, help=text)


def _bus_arguments(g: argparse._ArgumentGroup) -> None:
    from sysid.experiment.runner import INTERFACES
    from sysid.experiment.session import ACK_FLAG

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


def _experiment_arguments(g: argparse._ArgumentGroup) -> None:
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


def _safety_arguments(g: argparse._ArgumentGroup) -> None:
    from sysid.experiment.runner import EMULATED_WATCHDOG_S, Limits

    d = Limits()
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


def _emulator_arguments(g: argparse._ArgumentGroup) -> None:
    _repeatable(
        g,
        "--emulate-effect",
        "NAME",
        "extra tribology effect on top of Coulomb + viscous + inertia (e.g. stribeck, cogging, latency, deadzone); "
        "repeatable",
    )
    g.add_argument("--emulate-J", type=float, help="emulated inertia [kg m^2]")
    g.add_argument("--emulate-Dc", type=float, help="emulated Coulomb friction [N m]")
    g.add_argument("--emulate-Dv", type=float, help="emulated viscous friction [N m s/rad]")
    _repeatable(g, "--emulate-param", "NAME=VALUE", "any other parameter of the emulated model (repeatable)")
    fault = "inject a fault: overtemp, encoder, drop (VALUE = duration s), latency (VALUE = delay s); repeatable"
    _repeatable(g, "--emulate-fault", "KIND@T[:VALUE][/MOTOR]", fault)
    g.add_argument("--emulate-seed", type=int, default=0, help="noise seed of the emulated sensors")
    g.add_argument("--emulate-qd-noise", type=float, help="velocity noise std [rad/s] (default 0.02)")


def _twin_arguments(g: argparse._ArgumentGroup) -> None:
    g.add_argument(
        "--emulate-robot",
        action="store_true",
        help="run the emulated robot twin (implied by --experiment balance; a real robot is out of scope)",
    )
    _repeatable(
        g,
        "--twin-effect",
        "NAME=VALUE",
        "concealed physics of the twin, e.g. com_offset_x=0.02, latency=0.015, torsion_scale=5, imu_pitch_deg=1.5, "
        "wheel_torque_scale_1=0.8, or a structural difference from the model: integrator=rk4, timestep_ms=0.5, "
        "ball_radius_scale=1.01, wheel_zenith_offset_deg=0.5, n_rollers=8, torso_inertia_ixz=0.02, arm_offset_x=0.03 "
        "(repeatable; names: rl.twin.EFFECT_OPTIONS)",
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


# options that belong to one kind of experiment only (a motor profile or the balance twin)
_TWIN_ONLY = ("--emulate-robot", "--twin-effect", "--jitter", "--seed", "--robot-config", "--script")
_MOTOR_ONLY = ("motors", "ramp_rate", "peak", "hold", "rest", "directions", "cycles", "lead", "levels")
_MOTOR_ONLY += ("amplitude", "offset", "f0", "f1", "emulate_J", "emulate_Dc", "emulate_Dv", "emulate_qd_noise")
_MOTOR_LISTS = ("emulate_effect", "emulate_param", "emulate_fault")


def _options(cls: type, args: argparse.Namespace, prefix: str = "", **nested: Any) -> Any:
    """``cls`` (an options dataclass) from the parsed arguments named ``prefix`` + field name (lists as tuples)."""
    names = [f.name for f in dataclasses.fields(cls) if f.name not in nested]
    values = {n: getattr(args, prefix + n) for n in names}
    return cls(**{n: tuple(v) if isinstance(v, list) else v for n, v in values.items()}, **nested)


def run(args: argparse.Namespace) -> int:
    return _run_balance(args) if args.experiment == "balance" else _run_motors(args)


def _run_motors(args: argparse.Namespace) -> int:
    from sysid.experiment import session as S

    _refuse(
        [o for o in _TWIN_ONLY if getattr(args, o[2:].replace("-", "_")) not in (None, False, [])],
        "only to --experiment balance",
    )
    profile, emulator = _options(S.ProfileOptions, args), _options(S.EmulatorOptions, args, "emulate_")
    plan = S.plan_motor_log(_options(S.MotorLogOptions, args, profile=profile, emulator=emulator))
    if args.dry_run:
        print(plan.describe())
        return 0
    plan.check_bus()
    out = new_recording(args.out, bool(args.force), "REC.mcap")
    plan.check_peak()
    result = S.run_motor_log(plan, out, args.note, " ".join(sys.argv), None if args.quiet else S.RunProgress())
    stopped = f"{result.message}; motors stopped, recording closed" if result.reason == "interrupted" else None
    return _report(S.run_summary(plan, result, out), stopped)


def _run_balance(args: argparse.Namespace) -> int:
    """The emulated robot twin balancing through its command script, written step by step to MCAP."""
    from rl.twin import balance_log as B

    if args.interface != "virtual":
        raise BallbotError(
            f"--experiment balance runs the emulated robot twin only (--interface virtual); a real robot on "
            f"{args.interface} is out of scope"
        )
    given = [o for o in _MOTOR_ONLY if getattr(args, o) is not None] + [o for o in _MOTOR_LISTS if getattr(args, o)]
    _refuse(["--" + o.replace("_", "-") for o in given], "to the motor experiments, not balance")
    plan = B.plan_balance_log(_options(B.BalanceLogOptions, args))
    if args.dry_run:
        print(plan.describe())
        return 0
    out = new_recording(args.out, bool(args.force), "ROBOT.mcap")
    rec = B.run_balance_log(plan, out, args.note, " ".join(sys.argv), None if args.quiet else B.TwinProgress())
    stopped = "stopped by a signal; recording closed" if rec.meta["run_end"]["status"] == "interrupted" else None
    return _report(B.balance_summary(plan, rec, out), stopped)


def _refuse(options: list[str], where: str) -> None:
    """One line naming the given options that belong to the other kind of experiment (``where`` they apply)."""
    if options:
        raise BallbotError(f"{', '.join(options)} appl{'ies' if len(options) == 1 else 'y'} {where}")


def _report(summary: str, stopped: str | None) -> int:
    """The summary on stdout (exit 0), or after a signal on stderr (exit 130): the recording is closed either way."""
    if stopped is not None:
        sys.stderr.write(f"ballbot log: {stopped}: {summary}\n")
        return 130
    print(f"recorded {summary}")
    return 0
