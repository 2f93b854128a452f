"""The balance experiment as ``ballbot log --experiment balance`` runs it: the options checked into a plan
(concealed effects, command script, run settings, robot description), the plan's dry-run text, the run written
step by step to MCAP with a progress line, and its summary.

Messages name the command's options (``--duration``, ...): they answer what was typed.
"""

from __future__ import annotations

import math
import sys
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from model_gen.params import RobotParams
from model_gen.robot_config import RobotConfig, read_robot_config
from rl.twin.effects import ConcealedEffects, parse_effects
from rl.twin.run import TwinFallError, TwinRunOptions, run_twin
from rl.twin.script import BalanceScript
from sysid.signals import StopSignals
from tribology.errors import BallbotError


@dataclass(frozen=True)
class BalanceLogOptions:
    """A balance run as asked for: concealed effects as NAME=VALUE, run length [s] (None: 60), control rate [Hz]
    (None: 100), control period jitter [s] (None: 0), seed (None: 0), script name (None: mixed) and a robot
    description file (None: asRoBallet)."""

    twin_effect: tuple[str, ...] = ()
    duration: float | None = None
    rate: float | None = None
    jitter: float | None = None
    seed: int | None = None
    script: str | None = None
    robot_config: str | None = None


@dataclass(frozen=True)
class BalancePlan:
    """A checked balance run: what is concealed, the script, the run settings, the robot and its description."""

    effects: ConcealedEffects
    script: BalanceScript
    run: TwinRunOptions
    params: RobotParams
    config: RobotConfig | None

    def concealed(self) -> str:
        return ", ".join(self.effects.active()) or "nothing"

    def describe(self) -> str:
        """The dry-run text: the run, then every script segment with its command (and push force), then that
        nothing was simulated."""
        r, robot = self.run, (self.config.name or self.config.path) if self.config else "asRoBallet"
        lines = [
            f"balance twin: {self.script.duration:g} s at {r.rate_hz:g} Hz (jitter {r.jitter:g} s), seed {r.seed}, "
            f"robot {robot}; concealed: {self.concealed()}"
        ]
        for seg in self.script.segments():
            extra = f" force {[round(f, 1) for f in seg.force[:2]]} N" if seg.kind == "push" else ""
            lines.append(f"  {seg.t0:6.2f}-{seg.t1:6.2f} s  {seg.kind:7s} cmd {[round(c, 3) for c in seg.cmd]}{extra}")
        lines.append("dry run: nothing simulated")
        return "\n".join(lines)


def plan_balance_log(o: BalanceLogOptions) -> BalancePlan:
    """Check the options and build the plan; BallbotError (one line) on the first bad option."""
    effects = parse_effects(list(o.twin_effect))
    duration = 60.0 if o.duration is None else float(o.duration)
    rate = 100.0 if o.rate is None else float(o.rate)
    jitter = 0.0 if o.jitter is None else float(o.jitter)
    seed = 0 if o.seed is None else int(o.seed)
    if not (math.isfinite(duration) and 1.0 <= duration <= 3600.0):
        raise BallbotError(f"--duration {duration:g} s outside 1..3600 s")
    run = TwinRunOptions(rate_hz=rate, jitter=jitter, seed=seed)
    script = BalanceScript.named(o.script or "mixed", seed=seed, duration=duration)
    config = read_robot_config(o.robot_config) if o.robot_config else None
    return BalancePlan(effects, script, run, config.params if config else RobotParams(), config)


class TwinProgress:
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


def run_balance_log(plan: BalancePlan, out: Path, note: str, command_line: str, progress: TwinProgress | None):
    """Run the plan into ``out`` (MCAP, step by step), stopped cleanly by SIGINT/SIGTERM; the note, the command line
    and the robot description go into the metadata. Returns the ``RobotRecording``; TwinFallError (naming the
    file, closed with status 'aborted') when the twin falls."""
    extra: dict[str, Any] = {"note": note, "command_line": command_line}
    if plan.config is not None:
        extra["robot_config"] = {k: v for k, v in plan.config.provenance().items() if k != "contents"}
    try:
        with StopSignals() as signals:
            return run_twin(
                plan.params,
                plan.effects,
                plan.script,
                plan.run,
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


def balance_summary(plan: BalancePlan, rec: Any, out: Path) -> str:
    """One line: duration and rate -> file, what was concealed, the largest IMU tilt change [deg], wall time [s]."""
    tilt = float(np.degrees(np.abs(rec.rpy()[:, :2] - rec.rpy()[0, :2]).max())) if rec.n else 0.0
    return (
        f"balance twin {rec.duration:.1f} s at {plan.run.rate_hz:g} Hz ({rec.n} steps) -> {out}: concealed "
        f"{plan.concealed()}; max IMU tilt change {tilt:.1f} deg, wall "
        f"{rec.meta['run_end']['measured']['wall_s']:.1f} s"
    )
