"""The options of a PPO training run (:func:`rl.training.ppo.train`): one frozen object and its checks.

:class:`TrainConfig` holds what ``ballbot train`` (and every run of ``ballbot sweep``) asks for,
grouped by what it decides: the models (:class:`ModelSource`), the environment (:class:`EnvOptions`),
the PPO hyper-parameters (:class:`PPOSettings`, defaults the paper's setup), the DAgger warm start
(:class:`WarmStartConfig`, :class:`DAggerConfig`), the checkpoints (:class:`CheckpointOptions`) and
this session (:class:`SessionOptions`). Steps are environment (control) steps of 0.01 s.

The ranges of the numeric options (:data:`OPTION_RANGES`, :func:`check_ranges`) and the checks of
options that contradict each other (:meth:`TrainConfig.check`) live here too, so that a bad option
ends in one line (:class:`TrainError`) before anything is written. The module imports no RL stack,
so the command line can build a config without loading torch.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import asdict, dataclass, field, replace
from pathlib import Path
from typing import Any

from tribology.errors import BallbotError

PAPER_N_ENVS = 8  # the paper's parallel environments (Learning Algorithm & Training Setup)
CHECKPOINT_MINUTES = 10.0  # default wall-time interval [min] of the checkpoints (besides the step interval)
DAGGER_SEED = 7_000_000  # trial seeds of the imitation rollouts (the benchmark's evaluation uses small seeds)
WARM_START_LOG_STD = -2.3  # initial log std after a warm start unless --log-std-init says otherwise (sigma 0.1)
FRICTION_RANGE_FIELDS = ("floor_slide", "wheel_coulomb", "torsion")  # DomainRandomization ranges a run may replace

# option -> (kind, bound): "least" integers at least the bound, "positive" finite > 0, "off_or_positive" >= 0
SEED_MAX = 2**32 - 1  # stable-baselines3 seeds numpy's legacy generator, whose seeds are 0 .. 2**32 - 1
OPTION_RANGES: dict[str, tuple[str, float]] = {
    "steps": ("least", 1),
    "envs": ("least", 1),
    "n_steps": ("least", 1),
    "seed": ("least", 0),
    "settle_steps": ("least", 0),
    "checkpoint_every": ("least", 1),
    "torque_limit": ("positive", 0),
    "sigma": ("positive", 0),
    "time_limit": ("positive", 0),
    "checkpoint_minutes": ("off_or_positive", 0),
}


# the paper's ablation switches, and two that are not the paper's: "quadratic-reward" (the tracking
# kernel the benchmark's STD weighs, rl.envs.reward.kernel_value) and "recovery-reward" (quadratic
# tracking terms added to the paper's, rl.envs.config.RECOVERY_WEIGHTS)
ABLATIONS = (
    "arm-obs",
    "tanh-reward",
    "exp-reward",
    "quadratic-reward",
    "recovery-reward",
    "w/o-imu-noise",
    "w/o-friction-randomization",
)


class TrainError(BallbotError):
    """A training run cannot be started or resumed as asked."""


def check_ranges(**values: float | None) -> None:
    """Refuse an out-of-range training option in one line (TrainError), before anything is written.

    ``values``: option name of :data:`OPTION_RANGES` -> value (None: not given, not checked).
    """
    for name, value in values.items():
        if value is None:
            continue
        kind, bound = OPTION_RANGES[name]
        option = "--" + name.replace("_", "-")
        if kind == "least" and value < bound:
            raise TrainError(f"{option} must be at least {bound:g} (got {value})")
        if name == "seed" and value > SEED_MAX:
            raise TrainError(f"{option} must be at most 2**32 - 1 = {SEED_MAX} (got {value})")
        if kind == "positive" and not (value > 0 and math.isfinite(value)):
            raise TrainError(f"{option} must be positive (got {value})")
        if kind == "off_or_positive" and not (value >= 0 and math.isfinite(value)):
            raise TrainError(f"{option} must be 0 (off) or positive (got {value})")


def overrides_for(task: str, ablations: Sequence[str], sigma: float | None) -> dict[str, Any]:
    """EnvConfig overrides for the paper's ablation names (:data:`ABLATIONS`) and a tracking kernel width
    ``sigma`` (EnvConfig.sigma: [m/s] for velocity tracking, the position-heading kernel's for station keeping)."""
    o: dict[str, Any] = {}
    for a in ablations:
        if a == "arm-obs":
            o["arm_obs"] = True
        elif a == "tanh-reward":
            o["kernel"] = "tanh"
        elif a == "exp-reward":
            o["kernel"] = "exp"
        elif a == "quadratic-reward":
            o["kernel"] = "quadratic"
        elif a == "recovery-reward":
            from rl.envs.config import RECOVERY_WEIGHTS, REWARD_WEIGHTS

            if task != "velocity":
                raise BallbotError("--ablation recovery-reward adds velocity-tracking terms (--task velocity)")
            o["weights"] = {**REWARD_WEIGHTS[task], **RECOVERY_WEIGHTS}
        elif a == "w/o-imu-noise":
            o["gyro_noise"] = 0.0
        elif a == "w/o-friction-randomization":
            o["friction"] = None
    if sigma is not None:
        o["sigma"] = sigma
    return o


@dataclass(frozen=True)
class ModelSource:
    """Where a new run's training and evaluation models come from (one of ``model`` and ``fit``)."""

    model: str | None = None  # a model_gen robot MJCF; its twin with the other ball joint is regenerated from it
    fit: str | None = None  # a fit report: both models generated from it, the wheel Coulomb range from its Dc
    free_ball: bool = False  # PPO steps the free-ball evaluation model instead of its virtual-joint twin


@dataclass(frozen=True)
class EnvOptions:
    """The training environment: EnvConfig fields replaced, and the friction ranges of a new run."""

    # EnvConfig field -> value (ablations, sigma, settle_steps, torque_limit [N m]); on resume too (e.g. a
    # sigma curriculum), except the torque limit, which sets the run's action scale
    overrides: Mapping[str, Any] = field(default_factory=dict)
    # new runs: DomainRandomization fields of FRICTION_RANGE_FIELDS -> (low, high), or None for off, that
    # replace those of the run's ranges (the fit report's or the paper's); ``ballbot sweep``'s friction axes
    friction_ranges: Mapping[str, Sequence[float] | None] | None = None
    # new runs: a robot diagnosis report whose confidence intervals set the friction ranges
    # (rl.randomization.ranges_from_robot_report), for PPO and every warm-start trial
    randomize_from: str | Path | None = None


@dataclass(frozen=True)
class PPOSettings:
    """PPO hyper-parameters of a new run (a resumed run keeps its own); defaults: the paper's setup, else SB3's."""

    n_steps: int = 2048  # rollout steps per environment and update
    batch_size: int = 512  # minibatch size [samples]
    n_epochs: int = 10  # passes over each rollout
    net_arch: tuple[int, ...] = (64, 64)  # hidden layer widths of the actor and of the critic
    activation: str = "tanh"  # hidden-layer activation (recorded; the networks are built with tanh)
    learning_rate: float = 3e-4  # Adam step size
    gamma: float = 0.99  # discount factor per control step
    gae_lambda: float = 0.95  # GAE lambda
    clip_range: float = 0.2  # PPO ratio clip
    ent_coef: float = 0.0  # entropy bonus weight
    log_std_init: float = 0.0  # initial log std of the Gaussian policy (actions in [-1, 1])
    norm_reward: bool = True  # VecNormalize scales the rewards by the running return's std
    target_kl: float | None = None  # an update's epochs stop once the KL to the rollout policy exceeds 1.5 x this

    def check(self) -> None:
        """Refuse a step size, KL target or discount out of range in one line (the command line's options)."""
        if not self.learning_rate > 0:
            raise TrainError(f"--learning-rate must be positive (got {self.learning_rate})")
        if self.target_kl is not None and not self.target_kl > 0:
            raise TrainError(f"--target-kl must be positive (got {self.target_kl})")
        if not 0 < self.gamma <= 1:
            raise TrainError(f"--gamma must be in (0, 1] (got {self.gamma})")

    def to_json(self, n_envs: int) -> dict[str, Any]:
        """The ``ppo`` record of config.json: ``n_envs`` parallel environments, then these settings."""
        return {"n_envs": n_envs, **asdict(self), "net_arch": list(self.net_arch)}


@dataclass(frozen=True)
class DAggerConfig:
    """The schedule of a DAgger imitation (:func:`rl.training.imitation.dagger`)."""

    iterations: int = 3  # teacher-labelled rounds; the student refitted on all data after each
    trials_per_level: int = 12  # full-length trials per benchmark level and iteration
    levels: tuple[int, ...] = (1, 2, 3, 4)  # benchmark levels (rl.tasks.LEVELS)
    horizon: int | None = None  # control steps of the full trials (None: the protocol's)
    transient_trials_per_level: int = 0  # more trials per level and iteration that run only the first steps
    transient_horizon: int = 150  # control steps of the transient trials (the recovery from the initial state)
    epochs: int = 40  # epochs of each refit of the actor
    betas: tuple[float, ...] | None = None  # per iteration, probability that the teacher drives a trial
    seed: int = DAGGER_SEED  # trial seed of iteration 0 (iteration i: seed + i)


@dataclass(frozen=True)
class WarmStartConfig:
    """``--warm-start lqr``: DAgger from the memoryless LQR of the evaluation model, then PPO (new runs).

    The defaults are those of the shipped policies (docs/rl.md, "Warm start").
    """

    teacher: str = "lqr-static"  # the only teacher: the static LQR (rl.benchmark.evaluate.teacher_factory)
    dagger: DAggerConfig = DAggerConfig(
        iterations=6, trials_per_level=12, levels=(1, 2, 3, 4), horizon=1000, transient_trials_per_level=36
    )
    critic_warmup_rollouts: int = 3  # first PPO rollouts in which only the critic learns (the actor is kept)

    def changed(self, **counts: int | None) -> WarmStartConfig:
        """These options with ``counts`` (fields of this or of :class:`DAggerConfig`; None: kept) replaced,
        refused in one line when out of range (named by the command line's options)."""
        given = {k: v for k, v in counts.items() if v is not None}
        critic = given.pop("critic_warmup_rollouts", self.critic_warmup_rollouts)
        d = replace(self.dagger, **given)
        if d.iterations < 1:
            raise TrainError("--warm-start-iterations must be at least 1")
        if critic < 0:
            raise TrainError("--critic-warmup-rollouts must be 0 or more")
        for option, value, least in (
            ("--warm-start-trials", d.trials_per_level, 1),
            ("--warm-start-transient-trials", d.transient_trials_per_level, 0),
            ("--warm-start-epochs", d.epochs, 1),
        ):
            if value < least:
                raise TrainError(f"{option} must be at least {least} (got {value})")
        return replace(self, dagger=d, critic_warmup_rollouts=critic)

    def to_json(self) -> dict[str, Any]:
        """The options as config.json's ``warm_start`` record starts."""
        d = self.dagger
        return {
            "teacher": self.teacher,
            "iterations": d.iterations,
            "trials_per_level": d.trials_per_level,
            "levels": list(d.levels),
            "horizon": d.horizon,
            "critic_warmup_rollouts": self.critic_warmup_rollouts,
            "transient_trials_per_level": d.transient_trials_per_level,
            "transient_horizon": d.transient_horizon,
            "epochs": d.epochs,
        }


WARM_START = WarmStartConfig()  # the shipped policies' warm start


@dataclass(frozen=True)
class CheckpointOptions:
    """When checkpoints (``checkpoints/ppo_<steps>_steps.zip`` and normalization) are written."""

    every: int = 200_000  # at every multiple of this many PPO steps
    minutes: float | None = CHECKPOINT_MINUTES  # and after this wall time [min] without one (None or 0: off)


@dataclass(frozen=True)
class SessionOptions:
    """How this session runs (may change between the sessions of a run)."""

    n_envs: int | None = None  # parallel environments (None: PAPER_N_ENVS for a new run, the run's own on resume)
    subproc: bool = True  # one worker process per environment (SubprocVecEnv) when there are several
    progress: bool = True  # a progress bar, and the warm start's lines
    time_limit: float | None = None  # stop this session after this wall time [s] and save as usual


@dataclass(frozen=True)
class TrainConfig:
    """Everything :func:`rl.training.ppo.train` needs to train (or resume) one PPO run."""

    task: str  # "velocity" or "station"
    out: Path  # the run directory (a str is taken as a path)
    steps: int = 4_000_000  # total PPO steps of the run, all sessions (the paper's 4e6)
    seed: int = 0  # seed of PPO and of the environments
    resume: bool = False  # continue the run in ``out`` (from its newest checkpoint if that is ahead) up to ``steps``
    force: bool = False  # a new run replaces the run in ``out`` (removed once the inputs are checked)
    models: ModelSource = ModelSource()  # new runs only
    env: EnvOptions = EnvOptions()
    ppo: PPOSettings = PPOSettings()  # new runs only
    warm_start: WarmStartConfig | None = None  # new runs only; its environment steps are recorded separately
    checkpoints: CheckpointOptions = CheckpointOptions()
    session: SessionOptions = SessionOptions()

    def __post_init__(self) -> None:
        object.__setattr__(self, "out", Path(self.out))

    def check(self) -> None:
        """Refuse an unknown task, out-of-range numbers and options a resumed run cannot take, in one line."""
        from rl.tasks import TASKS

        if self.task not in TASKS:
            raise TrainError(f"unknown task {self.task!r} (velocity or station)")
        check_ranges(
            steps=self.steps,
            envs=self.session.n_envs,
            checkpoint_every=self.checkpoints.every,
            checkpoint_minutes=self.checkpoints.minutes,
            time_limit=self.session.time_limit,
        )
        env = self.env
        if self.resume and self.force:
            raise TrainError("--resume continues the run in --out and --force replaces it; give one of them")
        if self.resume and self.models.free_ball:
            raise TrainError("--free-ball chooses the training model of a new run; --resume keeps the run's own")
        if self.resume and (env.friction_ranges or env.randomize_from):
            raise TrainError("friction ranges choose the randomization of a new run; --resume keeps the run's own")
        if env.randomize_from is not None and not Path(env.randomize_from).is_file():
            raise TrainError(f"--randomize-from {env.randomize_from}: no such file")
        unknown = set(env.friction_ranges or {}) - set(FRICTION_RANGE_FIELDS)
        if unknown:
            raise TrainError(f"unknown friction range {sorted(unknown)[0]!r} (floor_slide, wheel_coulomb, torsion)")
        if self.out.exists() and not self.out.is_dir():
            raise TrainError(f"--out {self.out} is not a directory")
