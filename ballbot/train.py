"""``ballbot train``: PPO (stable-baselines3) for velocity tracking or station keeping, the paper's setup.

The options become one :class:`rl.training.config.TrainConfig` (:func:`train_config`, also each run's
of ``ballbot sweep``; :mod:`rl.training.options`), which :func:`rl.training.ppo.train` trains; this module
prints what it returns.
"""

from __future__ import annotations

import argparse
import sys

from ballbot.paths import distinct_outputs, output_dir
from rl.training.config import ABLATIONS, CHECKPOINT_MINUTES, TrainConfig
from rl.training.options import config_from_options


def add_arguments(p: argparse.ArgumentParser) -> None:
    _add_run_arguments(p)
    _add_env_and_ppo_arguments(p)
    _add_warm_start_arguments(p)
    p.add_argument(
        "--free-ball",
        action="store_true",
        help="PPO on the free-ball evaluation model instead of the virtual-joint twin "
        "(for fine-tuning a --warm-start; not the paper's)",
    )
    p.add_argument(
        "--randomize-from",
        default=None,
        metavar="REPORT.json",
        help="randomization ranges from a robot diagnosis report (ballbot diagnose --json): a found "
        "wheel Coulomb, floor sliding or torsional friction or actuation latency gets its ci95 (at least +-20 %%), "
        "the others keep their ranges; a wheel delay needs the motors' delay buffer (--free-ball on a diagnosed "
        "model); with --warm-start every imitation trial is randomized too (new runs only)",
    )
    p.add_argument("--no-progress", action="store_true", help="no progress bar")


def _add_run_arguments(p: argparse.ArgumentParser) -> None:
    """Task, models, steps, seed and the run directory."""
    p.add_argument("--task", required=True, choices=("velocity", "station"))
    src = p.add_mutually_exclusive_group()
    src.add_argument(
        "--model",
        default=None,
        metavar="MODEL.xml",
        help="model_gen robot; the training twin with the virtual ball joint is regenerated from it",
    )
    src.add_argument(
        "--fit",
        default=None,
        metavar="FIT.json",
        help="fit report: models generated from it, wheel Coulomb range from its Dc and ci95",
    )
    p.add_argument("--steps", type=int, default=4_000_000, help="total environment steps (default 4e6, the paper's)")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--out", required=True, metavar="DIR", help="run directory (policy, normalization, config, logs)")
    p.add_argument("--resume", action="store_true", help="continue the run in --out up to --steps in total")
    p.add_argument(
        "--force",
        action="store_true",
        help="replace the run in --out: its policy, normalization, config, progress, learning curve, "
        "tb/ logs, checkpoints and validations are removed first",
    )
    p.add_argument("--envs", type=int, default=None, help="parallel environments (default 8, the paper's)")


def _add_env_and_ppo_arguments(p: argparse.ArgumentParser) -> None:
    """Ablations, PPO hyper-parameters, the environment's numbers, checkpoints and the time limit."""
    p.add_argument(
        "--ablation", action="append", default=[], choices=ABLATIONS, help="paper ablation switch (repeatable)"
    )
    for flag, type_, help_ in (
        ("--sigma", float, "tracking reward width (track-sigma ablation)"),
        ("--n-steps", int, "rollout steps per env and update (default 2048, the paper's)"),
        ("--log-std-init", float, "initial log std of the Gaussian policy (default 0, SB3's)"),
        (
            "--learning-rate",
            float,
            "Adam step size (default 3e-4, the paper's / SB3's; lower for fine-tuning a warm start)",
        ),
        (
            "--target-kl",
            float,
            "stop a PPO update's epochs early once the KL divergence to the rollout policy exceeds "
            "1.5 x this (default: off, the paper's setup)",
        ),
        ("--gamma", float, "discount factor (default 0.99, the paper's)"),
    ):
        p.add_argument(flag, type=type_, default=None, help=help_)
    p.add_argument(
        "--torque-limit",
        type=float,
        default=None,
        metavar="N_M",
        help="wheel torque [N m] of action 1 (default: the motors' ctrlrange, 5.5 N m); with "
        "--warm-start lqr, 2.2 is the teacher's own limit",
    )
    p.add_argument("--settle-steps", type=int, default=None, help="physics steps to settle contacts at reset")
    p.add_argument("--checkpoint-every", type=int, default=200_000, metavar="STEPS")
    p.add_argument(
        "--checkpoint-minutes",
        type=float,
        default=CHECKPOINT_MINUTES,
        metavar="M",
        help="also checkpoint after M minutes of wall time without a checkpoint (default 10; 0: off)",
    )
    p.add_argument(
        "--time-limit",
        type=float,
        default=None,
        metavar="S",
        help="stop this session after S seconds of wall time and save (for a fixed time budget)",
    )


def _add_warm_start_arguments(p: argparse.ArgumentParser) -> None:
    """``--warm-start lqr`` and its DAgger options."""
    p.add_argument(
        "--warm-start",
        choices=("lqr",),
        default=None,
        help="first imitate the memoryless LQR of the evaluation model (DAgger), then PPO (not the paper's)",
    )
    for flag, help_ in (
        ("--warm-start-iterations", "DAgger iterations (default 6)"),
        ("--warm-start-trials", "DAgger trials per level and iteration, full length (default 12)"),
        (
            "--warm-start-transient-trials",
            "more DAgger trials per level and iteration that run only the first 1.5 s, "
            "the recovery from the initial state (default 36)",
        ),
        ("--warm-start-epochs", "epochs of each DAgger refit (default 40)"),
        ("--critic-warmup-rollouts", "with --warm-start: rollouts in which only the critic learns (default 3)"),
    ):
        p.add_argument(flag, type=int, default=None, metavar="N", help=help_)


def train_config(args: argparse.Namespace) -> TrainConfig:
    """The training config of these options (``ballbot train`` and each run of ``ballbot sweep``): the output
    paths checked here, the rest by :func:`rl.training.options.config_from_options`."""
    output_dir(args.out, "--out")
    distinct_outputs(
        (("--out", args.out),),
        (("--model", args.model), ("--fit report", args.fit), ("--randomize-from report", args.randomize_from)),
    )
    return config_from_options(vars(args))


def run(args: argparse.Namespace) -> int:
    from rl.training.ppo import summary, train

    cfg = train(train_config(args))
    if cfg.get("interrupted"):
        it = cfg["interrupted"]
        sys.stderr.write(
            f"ballbot train: interrupted by {it['signal']} after {it['steps_done']} steps; saved policy.zip, "
            f"vecnormalize.pkl and config.json in {args.out} (--resume continues it)\n"
        )
        return int(it["exit_code"])
    print(summary(cfg, args.out))
    return 0
