"""Copy a run (or one of its checkpoints) into data/policies/<task>/ with repo-relative paths.

python scripts/ship.py RUN_DIR TASK [STEP]   (STEP: a checkpoint's step count or ws; default the final policy)

STEP must be what scripts/choose_checkpoint.py picks from RUN_DIR/val/.
"""

import json
import shutil
import sys
from pathlib import Path

from rl.policy.selection import VALIDATION_LEVEL_NAMES, choose
from rl.training.ppo import collect_progress, plot_learning_curve


def fail(message: str) -> int:
    print(message, file=sys.stderr)
    return 1


def relocate(c: dict, dst: Path, run: Path) -> dict:
    """Config ``c`` with its model and report paths pointing into the shipped folder ``dst``."""
    free_ball = c["env"]["model_path"] == c["provenance"]["eval_model"]["path"]  # ballbot train --free-ball
    c["env"]["model_path"] = str(dst / ("eval_model.xml" if free_ball else "train_model.xml"))
    c["provenance"]["train_model"]["path"] = str(dst / "train_model.xml")
    c["provenance"]["eval_model"]["path"] = str(dst / "eval_model.xml")
    c["provenance"]["fit_report"]["path"] = str(dst / "fit_report.json")
    if c.get("warm_start"):
        c["warm_start"]["model"] = str(dst / "eval_model.xml")
    c["run_dir"] = str(run)
    return c


def validation(run):
    """Every validation cell of scripts/validate.sh in RUN/val/<step>/val_L<level>.json."""
    out = {}
    for f in sorted((run / "val").glob("*/val_L*.json")):
        t = json.loads(f.read_text())
        for key, c in t["cells"].items():
            row = {"trials": t["trials"], "seed": t["seed"], "success_rate": c["success_rate"]}
            row.update({k: c[k] for k in ("mae", "std", "range_cm", "speed_cm_s", "final_error_cm") if k in c})
            out.setdefault(f.parent.name, {})[key] = row
    return out


def main() -> int:
    if len(sys.argv) not in (3, 4):
        return fail("usage: ship.py RUN_DIR TASK [STEP]")
    run, task = Path(sys.argv[1]), sys.argv[2]
    step = sys.argv[3] if len(sys.argv) > 3 else None

    rule_rows, rule_choice = choose(run, task)
    if (step or "final") != rule_choice:  # the shipped policy is the one the selection rule picks
        return fail(
            f"ship.py: the selection rule (choose_checkpoint.py) picks {rule_choice!r} for {run}, "
            f"not {step or 'final'!r}"
        )
    step = None if step == "final" else step  # validate.sh's name for the run's last policy
    dst = Path("data/policies") / task
    need = [run / "config.json", run / "models" / "train_vj.xml", run / "models" / "eval.xml"]
    need += [run / "warm_start" / f for f in ("policy.zip", "vecnormalize.pkl", "config.json")]
    if step and step != "ws":
        need += [
            run / "checkpoints" / f"ppo_{step}_steps.zip",
            run / "checkpoints" / f"ppo_vecnormalize_{step}_steps.pkl",
        ]
    elif not step:
        need += [run / "policy.zip", run / "vecnormalize.pkl"]
    if (run / "config.json").exists():
        need.append(Path(json.loads((run / "config.json").read_text())["provenance"]["fit_report"]["path"]))
    missing = [str(f) for f in need if not f.exists()]
    if missing:  # check everything before the shipped copy is replaced
        return fail("ship.py: missing " + ", ".join(missing))
    if dst.exists():
        shutil.rmtree(dst)
    (dst / "warm_start").mkdir(parents=True)
    cfg = json.loads((run / "config.json").read_text())
    if not (run / "learning_curve.png").exists():  # a run stopped from outside: rebuild from its TensorBoard csv
        plot_learning_curve(collect_progress(run), run / "learning_curve.png", f"PPO {task} (fine-tuning, discarded)")
    if step == "ws":
        shutil.copy(run / "warm_start" / "policy.zip", dst / "policy.zip")
        shutil.copy(run / "warm_start" / "vecnormalize.pkl", dst / "vecnormalize.pkl")
        run_cfg = cfg
        cfg = json.loads((run / "warm_start" / "config.json").read_text())
        cfg["ppo_run"] = {
            k: run_cfg.get(k) for k in ("steps_done", "wall_s", "sessions", "ppo")
        }  # the PPO stage, discarded
        others = [r["step"] for r in rule_rows if r["step"] != "ws" and "trials" in r]
        why = (
            f"no PPO checkpoint of the run ({', '.join(others)}) validated better than the imitation policy it started "
            "from"
            if others
            else "the imitation policy; no PPO checkpoint of this run was validated"
        )
        cfg["selected_checkpoint"] = {
            "steps": 0,
            "file": "warm_start/policy.zip",
            "how": f"validation seed 1, {VALIDATION_LEVEL_NAMES} (scripts/validate.sh): {why} (docs/results.md)",
            "ppo_steps_tried": int(run_cfg.get("steps_done", 0)),
        }
    elif step:
        shutil.copy(run / "checkpoints" / f"ppo_{step}_steps.zip", dst / "policy.zip")
        shutil.copy(run / "checkpoints" / f"ppo_vecnormalize_{step}_steps.pkl", dst / "vecnormalize.pkl")
        cfg["selected_checkpoint"] = {
            "steps": int(step),
            "of_run_steps": cfg["steps_done"],
            "file": f"checkpoints/ppo_{step}_steps.zip",
            "how": f"validation seed 1, {VALIDATION_LEVEL_NAMES} (scripts/validate.sh); evaluation seed 0",
        }
        cfg["env_steps_total"] = int(step) + cfg["warm_start"]["env_steps"]
        cfg["steps_done"] = int(step)
    else:
        shutil.copy(run / "policy.zip", dst / "policy.zip")
        shutil.copy(run / "vecnormalize.pkl", dst / "vecnormalize.pkl")
    for f in ("learning_curve.png", "progress.csv"):
        if (run / f).exists():  # progress.csv is written when a run ends by itself
            shutil.copy(run / f, dst / f)
    shutil.copy(run / "models" / "train_vj.xml", dst / "train_model.xml")
    shutil.copy(run / "models" / "eval.xml", dst / "eval_model.xml")
    shutil.copy(cfg["provenance"]["fit_report"]["path"], dst / "fit_report.json")
    for f in ("policy.zip", "vecnormalize.pkl"):
        shutil.copy(run / "warm_start" / f, dst / "warm_start" / f)

    if "selected_checkpoint" in cfg:
        cfg["selected_checkpoint"]["validation"] = validation(run)
        cfg["selected_checkpoint"]["rule"] = {
            "script": "scripts/choose_checkpoint.py",
            "choice": rule_choice,
            "scores": {r["step"]: r.get("score") for r in rule_rows if r["ok"]},
        }
    (dst / "config.json").write_text(json.dumps(relocate(cfg, dst, run), indent=2) + "\n")
    wcfg = json.loads((run / "warm_start" / "config.json").read_text())
    (dst / "warm_start" / "config.json").write_text(json.dumps(relocate(wcfg, dst, run), indent=2) + "\n")
    print("shipped", run, step or "final", "->", dst)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
