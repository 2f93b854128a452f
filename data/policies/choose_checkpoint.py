"""Checkpoint selection rule over the validation runs of data/policies/validate.sh (seed 1).

    python data/policies/choose_checkpoint.py RUN_DIR TASK

Candidates: every RUN_DIR/val/<step>/ with both val_L1.json and val_L3.json and 100 % success on
both. Score, lower is better: velocity, the sum over levels 1 and 3 and vx, vy, wz of MAE / the
paper's RL MAE; station, the mean range [cm] over levels 1 and 3. Prints every candidate and the
choice ("ws" is the imitation-only policy).
"""
import json
import sys
from pathlib import Path

sys.path.insert(0, ".")
from rl.benchmark import PAPER  # noqa: E402

run, task = Path(sys.argv[1]), sys.argv[2]
rows = []
for d in sorted((run / "val").iterdir()):
    cells = {}
    for level in (1, 3):
        f = d / f"val_L{level}.json"
        if f.exists():
            t = json.loads(f.read_text())
            cells[level] = (t["trials"], t["cells"][f"{task}/{level}"])
    if len(cells) < 2:
        continue
    ok = all(c["success_rate"] == 100.0 for _, c in cells.values())
    if task == "velocity":
        score = sum(m / p for lv, (_, c) in cells.items() for m, p in zip(c["mae"], PAPER["rl"][lv]["velocity"][1]))
    else:
        score = sum(c["range_cm"] for _, c in cells.values()) / len(cells)
    rows.append((d.name, ok, score, min(n for n, _ in cells.values())))
for name, ok, score, n in rows:
    print(f"{name:>8}: score {score:.3f}, {n} trials, {'100 % success' if ok else 'not 100 % success: excluded'}")
best = min((r for r in rows if r[1]), key=lambda r: r[2], default=None)
print("selected:", best[0] if best else "none")
