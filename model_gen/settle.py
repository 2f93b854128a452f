"""The one settle helper: step a robot while its free joints are held in place, so contacts and servos settle."""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass

import mujoco
import numpy as np

from model_gen.names import FREE_QUAT, at


@dataclass(frozen=True)
class Hold:
    """A free joint held at horizontal position ``xy`` [m] and orientation ``quat`` (w, x, y, z); free vertically."""

    qadr: int
    xy: np.ndarray
    quat: np.ndarray


def settle_held(
    m: mujoco.MjModel, d: mujoco.MjData, steps: int, holds: Sequence[Hold], keep: Mapping[int, float]
) -> None:
    """Step ``d`` ``steps`` times; after each step re-impose every hold and zero every velocity except ``keep``.

    ``keep`` maps a dof address to the factor its velocity is multiplied by each step (1.0 keeps it,
    0.5 damps it); every other dof is put at rest. The wheel torques are whatever ``d.ctrl`` holds.
    """
    keep_dofs = list(keep)
    factors = np.array([keep[i] for i in keep_dofs], dtype=float)
    for _ in range(steps):
        mujoco.mj_step(m, d)
        kept = factors * d.qvel[keep_dofs]
        for h in holds:
            d.qpos[h.qadr : h.qadr + 2] = h.xy
            d.qpos[at(h.qadr, FREE_QUAT)] = h.quat
        d.qvel[:] = 0.0
        d.qvel[keep_dofs] = kept
