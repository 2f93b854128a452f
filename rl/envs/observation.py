"""The paper's observation vector, shared by training and by trained policies in the benchmark."""

from __future__ import annotations

import math

import numpy as np

from model_gen.names import ARM_JOINTS

OBS_DIM = {"velocity": 16, "station": 17}


N_ARM_OBS = len(ARM_JOINTS)  # 10 head/arm joints replace x_COM (3) in the arm-obs ablation


def obs_dim(task: str, arm_obs: bool = False) -> int:
    return OBS_DIM[task] + (N_ARM_OBS - 3 if arm_obs else 0)


def build_obs(
    task: str,
    v_B: np.ndarray,
    tilt: tuple[float, float],
    com_or_arms: np.ndarray,
    gyro: np.ndarray,
    prev_a: np.ndarray,
    command: np.ndarray | None = None,
    pos_err: np.ndarray | None = None,
    yaw_err: float = 0.0,
) -> np.ndarray:
    """The paper's observation vector (float32); the same function serves training and the benchmark."""
    if task == "velocity":
        parts = [v_B[:2], command, tilt, com_or_arms, gyro, prev_a]
    else:
        parts = [v_B[:2], pos_err, [math.sin(yaw_err), math.cos(yaw_err)], tilt, com_or_arms, gyro, prev_a]
    return np.concatenate([np.asarray(p, dtype=np.float64).ravel() for p in parts]).astype(np.float32)
