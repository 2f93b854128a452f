"""The files of a training run directory (``ballbot train --out DIR``), named once for the trainer and the loader."""

from __future__ import annotations

import pickle
import re
from pathlib import Path
from typing import Any

RUN_SCHEMA = "ballbot-sysid/rl-policy/1"  # the "schema" key of a run's config.json
POLICY_FILE = "policy.zip"  # SB3 PPO policy
NORM_FILE = "vecnormalize.pkl"  # observation normalization statistics
CONFIG_FILE = "config.json"  # task, env config, PPO settings, steps, wall time, provenance
PROGRESS_FILE = "progress.csv"  # merged training progress of every resumed segment
LEARNING_CURVE_FILE = "learning_curve.png"
CHECKPOINT_DIR = "checkpoints"
TENSORBOARD_DIR = "tb"
WARM_START_DIR = "warm_start"  # the imitation policy a warm-started run began from
MODELS_DIR = "models"  # the training and evaluation MJCF of the run
MONITOR_DIR = "monitor"  # per-env episode CSVs (SB3 Monitor)
VALIDATION_DIR = "val"  # checkpoint validations (scripts/validate.sh)

# What makes a directory hold a run (a file, or a folder that is not empty); ``ballbot train --force``
# removes these and MONITOR_DIR before the new run writes anything. MODELS_DIR is regenerated instead
# (a --model given from there stays usable).
RUN_CONTENTS = (
    POLICY_FILE,
    NORM_FILE,
    CONFIG_FILE,
    PROGRESS_FILE,
    LEARNING_CURVE_FILE,
    CHECKPOINT_DIR,
    TENSORBOARD_DIR,
    WARM_START_DIR,
    VALIDATION_DIR,
)


def checkpoint_files(steps: int) -> tuple[str, str]:
    """(policy, normalization) file names in CHECKPOINT_DIR of the checkpoint at ``steps`` (SB3's names)."""
    return f"ppo_{steps}_steps.zip", f"ppo_vecnormalize_{steps}_steps.pkl"


def checkpoint_steps(out: Path) -> list[int]:
    """Step counts, ascending, of the checkpoints in ``out``/CHECKPOINT_DIR that have both their files."""
    steps = []
    for f in (Path(out) / CHECKPOINT_DIR).glob("ppo_*_steps.zip"):
        m = re.fullmatch(r"ppo_(\d+)_steps\.zip", f.name)
        if m and (f.parent / checkpoint_files(int(m.group(1)))[1]).exists():
            steps.append(int(m.group(1)))
    return sorted(steps)


# Classes in normalization files pickled under the module paths of earlier releases -> where they live now.
RENAMED_MODULES = {
    "rl.imitation": "rl.training.imitation",
    "rl.train": "rl.training.ppo",
    "rl.envs": "rl.envs.env",
    "rl.policy": "rl.policy.loading",
}


class _Unpickler(pickle.Unpickler):
    def find_class(self, module: str, name: str) -> Any:
        return super().find_class(RENAMED_MODULES.get(module, module), name)


def load_normalization(path: str | Path) -> Any:
    """The VecNormalize object of a run's NORM_FILE, also when an earlier release wrote it."""
    with Path(path).open("rb") as fh:
        return _Unpickler(fh).load()
