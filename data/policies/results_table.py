"""The PPO tables of docs/results.md from the evaluation JSON files in docs/results/ (run from the repository root).

    python data/policies/results_table.py          # the benchmark's default (rolling) reset, both tasks
    python data/policies/results_table.py rest     # with --velocity-reset rest (*_rest_* files)
"""
import json, sys
sys.path.insert(0, ".")
if sys.argv[1:] not in ([], ["rest"]):
    print("usage: results_table.py [rest]", file=sys.stderr)
    sys.exit(2)
REST = sys.argv[1:] == ["rest"]
from rl.benchmark import PAPER
from rl.scenarios import LEVEL_NAMES
R = "docs/results"
def cell(prefix, task, lv):
    try:
        return json.load(open(f"{R}/{prefix}_{task}_L{lv}.json"))["cells"][f"{task}/{lv}"]
    except FileNotFoundError:
        return None
f1 = lambda xs: " ".join(f"{x:.1f}" for x in xs)
def vt(c): return ("", "", "") if c is None else (f"{c['success_rate']:.0f}", f1(c["mae"]), f1(c["std"]))
def sk(c): return ("", "", "", "") if c is None else (f"{c['success_rate']:.0f}", f"{c['range_cm']:.1f}", f"{c['speed_cm_s']:.1f}", f"{c['final_error_cm']:.1f}")
if REST:
    rows = [("**shipped policy**, rest reset", "rl_rest", "rl_rest"),
            ("previous velocity policy (5.5 N m action scale, yaw weight 150), rest reset", "rl_prev_rest", None),
            ("LQR teacher, rest reset", "lqr_teacher_rest", None),
            ("LQR (issue 6), rest reset", "lqr_rest", None)]
else:
    rows = [("**shipped: imitation with transient trials** (velocity: 2.2 N m action scale, yaw weight 400)", "rl", "rl"),
            ("previous (velocity: 5.5 N m action scale, yaw weight 150; station: without transient trials)", "rl_prev", "rl_prev"),
            ("LQR teacher", "lqr_teacher", "lqr_teacher"),
            ("LQR (this repo, issue 6)", "lqr", "lqr")]
print("| Method | Arm configuration | VT success (%) | VT MAE vx vy wz (cm/s, 1e-2 rad/s) | VT STD | SK success (%) | SK range (cm) | SK speed (cm/s) | SK final error (cm) |")
print("|---|---|---|---|---|---|---|---|---|")
for lv in (1, 2, 3, 4):
    for name, pv, ps in rows:
        v = vt(cell(pv, "velocity", lv)); k = sk(cell(ps, "station", lv)) if ps else ("", "", "", "")
        print(f"| {name} | {LEVEL_NAMES[lv]} | {' | '.join(v)} | {' | '.join(k)} |")
    p = PAPER["rl"][lv]
    print(f"| RL (paper) | {LEVEL_NAMES[lv]} | {p['velocity'][0]} | {f1(p['velocity'][1])} | {f1(p['velocity'][2])} | {p['station'][0]} | {p['station'][1]} | {p['station'][2]} | / |")
