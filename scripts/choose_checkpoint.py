"""Checkpoint selection rule over the validation runs of scripts/validate.sh (seed 1).

    python scripts/choose_checkpoint.py RUN_DIR TASK [--levels 1,3,4] [--most-success]

The rule is ``rl.policy.selection.choose`` (candidates, score, ``--most-success``: its docstring). Prints every
step and why it is or is not a candidate, and the choice ("ws" is the imitation-only policy); exit 0 with a
choice, 1 without one, 2 on bad options. scripts/ship.py applies the same rule.
``--levels`` validates on other levels; ``--most-success`` (for a model on which no step holds every
trial, e.g. one with a latency the teacher does not compensate) makes the steps with the highest
success, summed over the levels, the candidates instead of those with 100 % on each.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from rl.policy.selection import VALIDATION_LEVELS, choose


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("run", metavar="RUN_DIR")
    ap.add_argument("task", choices=("velocity", "station"))
    ap.add_argument("--levels", default=",".join(map(str, VALIDATION_LEVELS)), help="comma-separated validation levels")
    ap.add_argument("--most-success", action="store_true", help="candidates: the highest success, not 100 %%")
    args = ap.parse_args()
    try:
        levels = tuple(int(v) for v in args.levels.split(","))
    except ValueError:
        print(
            f"choose_checkpoint.py: --levels {args.levels!r} is not a comma-separated list of levels", file=sys.stderr
        )
        return 2
    if not Path(args.run).is_dir():
        print(f"choose_checkpoint.py: {args.run}: no such run directory", file=sys.stderr)
        return 2
    rows, best = choose(Path(args.run), args.task, levels, args.most_success)
    for r in rows:
        score = f"score {r['score']:.3f}, " if r.get("ok") and "score" in r else ""
        trials = f"{r['trials']} trials, " if "trials" in r else ""
        print(f"{r['step']:>8}: {score}{trials}{'candidate' if r['ok'] else 'excluded: ' + r['why']}")
    print("selected:", best or "none")
    return 0 if best else 1


if __name__ == "__main__":
    sys.exit(main())
