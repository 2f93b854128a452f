"""What defines a training environment: its config (JSON-able, ablations are switches) and the reward weights."""

from __future__ import annotations

from dataclasses import asdict, dataclass, field, replace
from typing import Any

from rl.randomization import DomainRandomization
from rl.tasks import GYRO_NOISE_STD, HORIZON, TASKS
from tribology.errors import BallbotError

FRAME_SKIP = 5


PHYSICS_DT = 0.002  # s
QUADRATIC_SIGMA = 0.5  # m/s (and rad/s): the quadratic tracking kernel's default width


# The paper's Table tab:Learning_Reward: term -> weight (one place; the env multiplies and logs each term).
REWARD_WEIGHTS: dict[str, dict[str, float]] = {
    "velocity": {"lin_vel": 0.5, "yaw_vel": 0.5, "ang_vel": -0.1, "torque": -0.1, "action_rate": -0.1, "alive": 1.0},
    "station": {
        "pos_heading": 1.0,
        "ang_vel": -0.001,
        "tilt": -0.001,
        "torque": -0.01,
        "action_rate": -0.01,
        "alive": 1.0,
    },
}
# Not the paper's: quadratic tracking terms over the recovery from the reset, added to the paper's sharp
# ones by the ablation "recovery-reward" (weights of the velocity task; kernel max(-1, 1 - e^2/s^2) with
# s = QUADRATIC_SIGMA for both, rl.envs.reward)
RECOVERY_WEIGHTS: dict[str, float] = {"lin_vel_recovery": 0.25, "yaw_vel_recovery": 0.25}


class EnvError(BallbotError):
    """A training environment cannot be built as asked."""


@dataclass(frozen=True)
class EnvConfig:
    """Everything that defines a training environment (JSON-able; ablations are switches here).

    kernel: tracking reward shape, "exp" = exp(-e^2/sigma^2) or "tanh" = 1 - tanh(|e|/sigma);
    defaults are the paper's (velocity: exp, sigma 0.07; station: tanh, sigma 1); "quadratic" =
    max(-1, 1 - e^2/sigma^2) (not the paper's; velocity: sigma 0.5 m/s, and the yaw term the same width
    in rad/s, so both weigh the errors as the benchmark's STD does).
    torque_limit: |wheel torque| for action 1 [N m]; None = the motor ctrlrange.
    """

    task: str = "velocity"
    model_path: str | None = None  # robot MJCF (with the virtual ball joint for training); None = generated
    frame_skip: int = FRAME_SKIP
    horizon: int | None = None  # control steps; None = the paper's (1000 / 2000)
    weights: dict[str, float] | None = None  # None = REWARD_WEIGHTS[task]
    kernel: str | None = None
    sigma: float | None = None  # lin_vel (velocity) or pos_heading (station) kernel width
    sigma_w: float | None = None  # yaw_vel kernel width [rad/s] (velocity)
    arm_obs: bool = False
    gyro_noise: float = GYRO_NOISE_STD  # rad/s; 0 = the w/o-imu-noise ablation
    friction: DomainRandomization | None = field(
        default_factory=DomainRandomization
    )  # None = w/o friction randomization
    random_arms: bool = True
    tilt_deg: float = 5.0  # roll and pitch U(-x, x) at reset
    torque_limit: float | None = None
    settle_steps: int = 150  # physics steps to settle contacts and arms at reset (torso held)

    def resolved(self) -> EnvConfig:
        if self.task not in TASKS:
            raise EnvError(f"unknown task {self.task!r} (choose from {', '.join(TASKS)})")
        vel = self.task == "velocity"
        quadratic = self.kernel == "quadratic"
        default_sigma = (QUADRATIC_SIGMA if quadratic else 0.07) if vel else 1.0
        sigma = self.sigma if self.sigma is not None else default_sigma
        return replace(
            self,
            horizon=self.horizon or HORIZON[self.task],
            weights=dict(self.weights or REWARD_WEIGHTS[self.task]),
            kernel=self.kernel or ("exp" if vel else "tanh"),
            sigma=sigma,
            sigma_w=self.sigma_w if self.sigma_w is not None else (sigma if quadratic else 0.07),
        )

    def to_json(self) -> dict[str, Any]:
        return asdict(self.resolved())

    @classmethod
    def from_json(cls, d: dict[str, Any]) -> EnvConfig:
        d = dict(d)
        fr = d.get("friction")
        if isinstance(fr, dict):
            d["friction"] = DomainRandomization(**{k: (tuple(v) if isinstance(v, list) else v) for k, v in fr.items()})
        return cls(**d)
