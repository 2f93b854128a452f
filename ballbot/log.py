"""``ballbot log``: run a torque experiment on RobStride motors over CAN (or emulated) into MCAP.

    ballbot log --interface socketcan --channel can0 --motors 1,2,3 --model rs05 \\
        --experiment ramp --ramp-rate 0.1 --peak 0.3 --out REC.mcap --i-understand-motors-will-move
    ballbot log --interface virtual --motors 1 --emulate-Dc 0.12 --out REC.mcap   # no hardware
    ballbot log --experiment balance --twin-effect latency=0.015 --duration 60 --out ROBOT.mcap  # robot twin

The motor experiments run through ``sysid.experiment.session``, the balance twin through ``rl.twin.balance_log``;
the option groups are :mod:`ballbot.log_options`'s.
"""

from __future__ import annotations

import argparse
import dataclasses
import sys
from typing import Any

from ballbot.log_options import (
    bus_arguments,
    emulator_arguments,
    experiment_arguments,
    safety_arguments,
    twin_arguments,
)
from ballbot.paths import new_recording
from tribology.errors import BallbotError


def add_arguments(p: argparse.ArgumentParser) -> None:
    bus_arguments(p.add_argument_group("bus and motors"))
    experiment_arguments(p.add_argument_group("experiment"))
    safety_arguments(p.add_argument_group("safety limits"))
    emulator_arguments(p.add_argument_group("emulated motors (--interface virtual)"))
    twin_arguments(p.add_argument_group("emulated robot twin (--experiment balance)"))
    g = p.add_argument_group("output")
    g.add_argument("--out", help="MCAP file to write (required unless --dry-run)")
    g.add_argument("--force", action="store_true", help="overwrite --out if it exists")
    g.add_argument("--note", default="", help="operator note stored in the recording metadata")
    g.add_argument("--dry-run", action="store_true", help="print the planned profile and limits; touch no bus")
    g.add_argument("--quiet", action="store_true", help="no live progress line")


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


def _given(value: Any) -> bool:
    """Whether an option was given: 0 and 0.0 count (``0 == False`` in Python), None, False and [] do not."""
    return value is not None and value is not False and value != []


def run(args: argparse.Namespace) -> int:
    return _run_balance(args) if args.experiment == "balance" else _run_motors(args)


def _run_motors(args: argparse.Namespace) -> int:
    from sysid.experiment import session as S

    _refuse(
        [o for o in _TWIN_ONLY if _given(getattr(args, o[2:].replace("-", "_")))],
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
    given = [o for o in _MOTOR_ONLY + _MOTOR_LISTS if _given(getattr(args, o))]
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
