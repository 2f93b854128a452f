"""The ``ballbot`` command line: one entry point, one module per subcommand.

Each subcommand module provides ``add_arguments(parser)`` and ``run(args) -> int``
and is imported only when used, so ``ballbot fit`` does not load torch.
Errors derived from :class:`tribology.errors.BallbotError` (and bad options) end in
one line on stderr and a non-zero exit; set ``BALLBOT_DEBUG=1`` for tracebacks.
SIGTERM ends a command like SIGINT (one line, exit 143), unless the command handles it itself
(:class:`sysid.signals.StopSignals`: a motor experiment, a training).
"""

from __future__ import annotations

import argparse
import contextlib
import importlib
import importlib.util
import os
import signal
import sys
import threading
from collections.abc import Iterator
from typing import Any

from tribology.errors import BallbotError

# name -> (module, one-line help). Keep the table in data-flow order.
COMMANDS: dict[str, tuple[str, str]] = {
    "log": ("ballbot.log", "run a motor experiment over CAN (or emulated) and record it to MCAP"),
    "fit": ("ballbot.fit", "fit J, Dc, Dv (Coulomb + viscous + inertia) to motor recordings"),
    "diagnose": ("ballbot.diagnose", "locate sim-vs-real mismatch and name the missing physics"),
    "gen": ("ballbot.gen", "generate the roller-level robot or bench-rig MJCF from fit reports"),
    "lqr": ("ballbot.lqr", "design an LQR around upright from a generated model"),
    "train": ("ballbot.train", "train a PPO balancing policy on the identified model"),
    "sweep": ("ballbot.sweep", "run several trainings and their evaluations on Ray, one results table"),
    "eval": ("ballbot.eval", "run the paper's benchmark protocol on a controller"),
    "demo": ("ballbot.demo", "run the whole pipeline on bundled/emulated data"),
}


class _Parser(argparse.ArgumentParser):
    """ArgumentParser whose errors are one line."""

    def error(self, message: str) -> None:  # noqa: D401 - argparse API
        sys.stderr.write(f"{self.prog}: error: {message} (see {self.prog} --help)\n")
        raise SystemExit(2)


def _available() -> dict[str, tuple[str, str]]:
    out = {}
    for name, (module, help_) in COMMANDS.items():
        if importlib.util.find_spec(module) is not None:
            out[name] = (module, help_)
    return out


def build_parser(command: str | None = None) -> argparse.ArgumentParser:
    parser = _Parser(prog="ballbot", description="Sim-to-real toolkit for ball-balancing robots.")
    parser.add_argument("--version", action="store_true", help="print the tool version and exit")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND", parser_class=_Parser)
    for name, (module, help_) in _available().items():
        p = sub.add_parser(name, help=help_, description=help_)
        if name == command:
            importlib.import_module(module).add_arguments(p)
    return parser


class Terminated(KeyboardInterrupt):
    """SIGTERM arrived: raised where the command runs, handled like the KeyboardInterrupt of SIGINT."""


@contextlib.contextmanager
def _sigterm_as_interrupt() -> Iterator[None]:
    """Within the block SIGTERM raises :class:`Terminated` (once; a repeated SIGTERM is ignored while the
    command unwinds). Main thread only; the previous handler is restored after."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return

    def handler(signum: int, frame: Any) -> None:
        signal.signal(signal.SIGTERM, signal.SIG_IGN)
        raise Terminated()

    old = signal.signal(signal.SIGTERM, handler)
    try:
        yield
    finally:
        signal.signal(signal.SIGTERM, old)


def warn(prog: str, message: str) -> None:
    sys.stderr.write(f"{prog}: warning: {message}\n")


def main(argv: list[str] | None = None) -> int:
    argv = list(sys.argv[1:] if argv is None else argv)
    command = next((a for a in argv if not a.startswith("-")), None)
    parser = build_parser(command if command in COMMANDS else None)
    args = parser.parse_args(argv)
    if args.version:
        from sysid.provenance import tool_version

        print(f"ballbot-sysid {tool_version()}")
        return 0
    if not args.command:
        parser.print_help()
        return 2
    prog = f"ballbot {args.command}"
    try:
        with _sigterm_as_interrupt():
            module = importlib.import_module(COMMANDS[args.command][0])
            return int(module.run(args) or 0)
    except BallbotError as exc:
        if os.environ.get("BALLBOT_DEBUG"):
            raise
        sys.stderr.write(f"{prog}: error: {exc}\n")
        return exc.exit_code
    except Terminated:
        sys.stderr.write(f"{prog}: interrupted by SIGTERM\n")
        return 143
    except KeyboardInterrupt:
        sys.stderr.write(f"{prog}: interrupted\n")
        return 130
    except Exception as exc:  # last resort: still one line, never a traceback
        if os.environ.get("BALLBOT_DEBUG"):
            raise
        first = str(exc).strip().splitlines()[0] if str(exc).strip() else ""
        sys.stderr.write(f"{prog}: internal error: {type(exc).__name__}: {first} (BALLBOT_DEBUG=1 shows a traceback)\n")
        return 1


if __name__ == "__main__":  # pragma: no cover
    raise SystemExit(main())
