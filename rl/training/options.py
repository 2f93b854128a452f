"""``ballbot train``'s options as one :class:`~rl.training.config.TrainConfig` (also each run's of ``ballbot sweep``).

The options arrive as the command line stores them (``n_steps`` for ``--n-steps``, None for an option not
given). Out-of-range numbers and contradicting switches are refused here in one line, before anything is
written; :meth:`TrainConfig.check` (in :func:`rl.training.ppo.train`) refuses the rest. The paths are the
command's to check (``ballbot.paths``) before it calls :func:`config_from_options`.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

from rl.training.config import (
    OPTION_RANGES,
    WARM_START,
    WARM_START_LOG_STD,
    CheckpointOptions,
    EnvOptions,
    ModelSource,
    PPOSettings,
    SessionOptions,
    TrainConfig,
    WarmStartConfig,
    check_ranges,
    overrides_for,
)
from tribology.errors import BallbotError

PPO_OPTIONS = ("n_steps", "log_std_init", "learning_rate", "target_kl", "gamma")  # PPOSettings fields, as options
WARM_START_OPTIONS = (
    "warm_start_iterations",
    "critic_warmup_rollouts",
    "warm_start_trials",
    "warm_start_transient_trials",
    "warm_start_epochs",
)


def config_from_options(o: Mapping[str, Any]) -> TrainConfig:
    """The training config of the options ``o`` (option name -> value, as ``vars()`` of the parsed arguments)."""
    check_ranges(**{name: o[name] for name in OPTION_RANGES})  # train() refuses --resume --force
    if not o["resume"] and not (o["model"] or o["fit"]):
        raise BallbotError("give --model MODEL.xml or --fit FIT.json (or --resume)")
    overrides = {
        **overrides_for(o["task"], o["ablation"], o["sigma"]),
        **({"settle_steps": o["settle_steps"]} if o["settle_steps"] is not None else {}),
        **({"torque_limit": o["torque_limit"]} if o["torque_limit"] is not None else {}),
    }
    ppo = ppo_settings(o)
    return TrainConfig(
        task=o["task"],
        out=o["out"],
        steps=o["steps"],
        seed=o["seed"],
        resume=o["resume"],
        force=o["force"],
        models=ModelSource(model=o["model"], fit=o["fit"], free_ball=o["free_ball"]),
        env=EnvOptions(overrides=overrides, randomize_from=o["randomize_from"]),
        ppo=ppo,
        warm_start=warm_start_config(o),
        checkpoints=CheckpointOptions(o["checkpoint_every"], o["checkpoint_minutes"]),
        session=SessionOptions(n_envs=o["envs"], progress=not o["no_progress"], time_limit=o["time_limit"]),
    )


def ppo_settings(o: Mapping[str, Any]) -> PPOSettings:
    """PPO settings: the paper's setup, with what the options change (recorded in config.json)."""
    given = {name: o[name] for name in PPO_OPTIONS if o[name] is not None}
    warm = {"log_std_init": WARM_START_LOG_STD} if o["warm_start"] else {}  # std 1 would drown the imitated policy
    settings = PPOSettings(**{**warm, **given})
    settings.check()
    if given and o["resume"] and not o["warm_start"]:
        raise BallbotError(
            "--resume continues with the run's own PPO settings; drop "
            + ", ".join("--" + k.replace("_", "-") for k in given)
        )
    return settings


def warm_start_config(o: Mapping[str, Any]) -> WarmStartConfig | None:
    """The DAgger warm start of ``--warm-start lqr`` with the options' changes, or None without one."""
    if not o["warm_start"]:
        for name in WARM_START_OPTIONS:
            if o[name] is not None:
                raise BallbotError(f"--{name.replace('_', '-')} needs --warm-start lqr")
        return None
    if o["resume"]:
        raise BallbotError("--warm-start starts a new run; it cannot be combined with --resume")
    return WARM_START.changed(
        iterations=o["warm_start_iterations"],
        critic_warmup_rollouts=o["critic_warmup_rollouts"],
        trials_per_level=o["warm_start_trials"],
        transient_trials_per_level=o["warm_start_transient_trials"],
        epochs=o["warm_start_epochs"],
    )
