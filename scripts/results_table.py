"""The PPO tables of docs/results.md from the evaluation JSON files in docs/results/ (run from the repository root).

python scripts/results_table.py          # the benchmark's default (rolling) reset, both tasks
python scripts/results_table.py rest     # with --velocity-reset rest (*_rest_* files)
"""

from __future__ import annotations

import json
import sys
from pathlib import Path

from rl.benchmark.evaluate import PAPER
from rl.tasks import LEVEL_NAMES

RESULTS = Path("docs/results")
ROWS = [
    ("**shipped: imitation with transient trials** (velocity: 2.2 N m action scale, yaw weight 400)", "rl", "rl"),
    (
        "previous (velocity: 5.5 N m action scale, yaw weight 150; station: without transient trials)",
        "rl_prev",
        "rl_prev",
    ),
    ("LQR teacher", "lqr_teacher", "lqr_teacher"),
    ("LQR (`--controller lqr`)", "lqr", "lqr"),
]
ROWS_REST = [
    ("**shipped policy**, rest reset", "rl_rest", "rl_rest"),
    ("previous velocity policy (5.5 N m action scale, yaw weight 150), rest reset", "rl_prev_rest", None),
    ("LQR teacher, rest reset", "lqr_teacher_rest", None),
    ("LQR (`--controller lqr`), rest reset", "lqr_rest", None),
]


def cell(prefix: str, task: str, level: int) -> dict | None:
    """One benchmark cell from ``docs/results/<prefix>_<task>_L<level>.json``; None if not evaluated."""
    try:
        return json.loads((RESULTS / f"{prefix}_{task}_L{level}.json").read_text())["cells"][f"{task}/{level}"]
    except FileNotFoundError:
        return None


def one_decimal(xs) -> str:
    return " ".join(f"{x:.1f}" for x in xs)


def velocity_columns(c: dict | None) -> tuple[str, ...]:
    return ("", "", "") if c is None else (f"{c['success_rate']:.0f}", one_decimal(c["mae"]), one_decimal(c["std"]))


def station_columns(c: dict | None) -> tuple[str, ...]:
    if c is None:
        return ("", "", "", "")
    return (f"{c['success_rate']:.0f}", f"{c['range_cm']:.1f}", f"{c['speed_cm_s']:.1f}", f"{c['final_error_cm']:.1f}")


def main() -> int:
    if sys.argv[1:] not in ([], ["rest"]):
        print("usage: results_table.py [rest]", file=sys.stderr)
        return 2
    rows = ROWS_REST if sys.argv[1:] == ["rest"] else ROWS
    print(
        "| Method | Arm configuration | VT success (%) | VT MAE vx vy wz (cm/s, 1e-2 rad/s) | VT STD "
        "| SK success (%) | SK range (cm) | SK speed (cm/s) | SK final error (cm) |"
    )
    print("|---|---|---|---|---|---|---|---|---|")
    for lv in (1, 2, 3, 4):
        for name, pv, ps in rows:
            v = velocity_columns(cell(pv, "velocity", lv))
            k = station_columns(cell(ps, "station", lv)) if ps else ("", "", "", "")
            print(f"| {name} | {LEVEL_NAMES[lv]} | {' | '.join(v)} | {' | '.join(k)} |")
        p = PAPER["rl"][lv]
        print(
            f"| RL (paper) | {LEVEL_NAMES[lv]} | {p['velocity'][0]} | {one_decimal(p['velocity'][1])} "
            f"| {one_decimal(p['velocity'][2])} | {p['station'][0]} | {p['station'][1]} | {p['station'][2]} | / |"
        )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
