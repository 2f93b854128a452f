"""The files of a training run directory (``ballbot train --out DIR``), named once for the trainer and the loader."""

from __future__ import annotations

POLICY_FILE = "policy.zip"  # SB3 PPO policy
NORM_FILE = "vecnormalize.pkl"  # observation normalization statistics
CONFIG_FILE = "config.json"  # task, env config, PPO settings, steps, wall time, provenance
PROGRESS_FILE = "progress.csv"  # merged training progress of every resumed segment
LEARNING_CURVE_FILE = "learning_curve.png"
CHECKPOINT_DIR = "checkpoints"
TENSORBOARD_DIR = "tb"
WARM_START_DIR = "warm_start"  # the imitation policy a warm-started run began from
MODELS_DIR = "models"  # the training and evaluation MJCF of the run
