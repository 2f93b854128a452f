"""The paper's reward as named terms (tab:Learning_Reward); the environment weights and logs each term."""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from rl.envs.config import QUADRATIC_SIGMA, EnvConfig, EnvError

QUADRATIC_FLOOR = -1.0  # the quadratic kernel's lowest value: the two tracking terms never outweigh the alive bonus


def kernel_value(err_sq: float, sigma: float, kind: str) -> float:
    """Tracking kernel on a squared error: exp(-e^2/s^2), 1 - tanh(|e|/s), or max(-1, 1 - e^2/s^2)
    ("quadratic", not the paper's: the squared error the benchmark's STD pools, with a gradient over the
    whole recovery from the reset; floored so that falling never pays)."""
    if kind == "exp":
        return math.exp(-err_sq / sigma**2)
    if kind == "tanh":
        return 1.0 - math.tanh(math.sqrt(err_sq) / sigma)
    if kind == "quadratic":
        return max(QUADRATIC_FLOOR, 1.0 - err_sq / sigma**2)
    raise EnvError(f"unknown reward kernel {kind!r} (exp, tanh or quadratic)")


def reward_terms(task: str, cfg: EnvConfig, s: dict[str, Any]) -> dict[str, float]:
    """Unweighted reward terms of tab:Learning_Reward from the state summary ``s``.

    s: v_xy (body, m/s), cmd (3), w (3, body rad/s, true), roll, pitch, pos_err (2, m),
    yaw_err (rad), a, a_prev (normalized actions), healthy (bool).
    """
    c = cfg.resolved()
    a, ap = np.asarray(s["a"], float), np.asarray(s["a_prev"], float)
    w = np.asarray(s["w"], float)
    out = {"torque": float(a @ a), "action_rate": float((a - ap) @ (a - ap)), "alive": float(bool(s["healthy"]))}
    if task == "velocity":
        cmd = np.asarray(s["cmd"], float)
        ev = np.asarray(s["v_xy"], float) - cmd[:2]
        out["lin_vel"] = kernel_value(float(ev @ ev), c.sigma, c.kernel)
        out["yaw_vel"] = kernel_value(float((w[2] - cmd[2]) ** 2), c.sigma_w, c.kernel)
        out["ang_vel"] = float(w[0] ** 2 + w[1] ** 2)
        if "lin_vel_recovery" in c.weights:  # the recovery-reward terms (RECOVERY_WEIGHTS)
            out["lin_vel_recovery"] = kernel_value(float(ev @ ev), QUADRATIC_SIGMA, "quadratic")
            out["yaw_vel_recovery"] = kernel_value(float((w[2] - cmd[2]) ** 2), QUADRATIC_SIGMA, "quadratic")
    else:
        e = np.array([*np.asarray(s["pos_err"], float), float(s["yaw_err"])])
        out["pos_heading"] = kernel_value(float(e @ e), c.sigma, c.kernel)
        out["ang_vel"] = float(w @ w)
        out["tilt"] = float(s["roll"] ** 2 + s["pitch"] ** 2)
    return out
