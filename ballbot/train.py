"""``ballbot train``: PPO (stable-baselines3) for velocity tracking or station keeping, the paper's setup."""

from __future__ import annotations

import argparse
import json
import sys

from ballbot.paths import output_dir
from sysid.errors import BallbotError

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


def add_arguments(p: argparse.ArgumentParser) -> None:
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
    p.add_argument(
        "--ablation", action="append", default=[], choices=ABLATIONS, help="paper ablation switch (repeatable)"
    )
    p.add_argument("--sigma", type=float, default=None, help="tracking reward width (track-sigma ablation)")
    p.add_argument(
        "--n-steps", type=int, default=None, help="rollout steps per env and update (default 2048, the paper's)"
    )
    p.add_argument(
        "--log-std-init", type=float, default=None, help="initial log std of the Gaussian policy (default 0, SB3's)"
    )
    p.add_argument(
        "--learning-rate",
        type=float,
        default=None,
        help="Adam step size (default 3e-4, the paper's / SB3's; lower for fine-tuning a warm start)",
    )
    p.add_argument(
        "--target-kl",
        type=float,
        default=None,
        help="stop a PPO update's epochs early once the KL divergence to the rollout policy exceeds "
        "1.5 x this (default: off, the paper's setup)",
    )
    p.add_argument("--gamma", type=float, default=None, help="discount factor (default 0.99, the paper's)")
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
        default=10.0,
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
    p.add_argument(
        "--warm-start",
        choices=("lqr",),
        default=None,
        help="first imitate the memoryless LQR of the evaluation model (DAgger), then PPO (not the paper's)",
    )
    p.add_argument("--warm-start-iterations", type=int, default=None, metavar="N", help="DAgger iterations (default 6)")
    p.add_argument(
        "--warm-start-trials",
        type=int,
        default=None,
        metavar="N",
        help="DAgger trials per level and iteration, full length (default 12)",
    )
    p.add_argument(
        "--warm-start-transient-trials",
        type=int,
        default=None,
        metavar="N",
        help="more DAgger trials per level and iteration that run only the first 1.5 s, "
        "the recovery from the initial state (default 36)",
    )
    p.add_argument(
        "--warm-start-epochs", type=int, default=None, metavar="N", help="epochs of each DAgger refit (default 40)"
    )
    p.add_argument(
        "--critic-warmup-rollouts",
        type=int,
        default=None,
        metavar="N",
        help="with --warm-start: rollouts in which only the critic learns (default 3)",
    )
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


def overrides_for(task: str, ablations: list[str], sigma: float | None) -> dict:
    """EnvConfig overrides for the paper's ablation names."""
    o: dict = {}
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


def ppo_overrides(args: argparse.Namespace) -> dict:
    """PPO settings that differ from the paper's setup (recorded in config.json)."""
    from rl.training.ppo import WARM_START_LOG_STD

    o: dict = {}
    if getattr(args, "warm_start", None) and args.log_std_init is None:
        o["log_std_init"] = WARM_START_LOG_STD  # std 1 would drown the imitated policy in noise
    if args.n_steps is not None:
        o["n_steps"] = args.n_steps
    if args.log_std_init is not None:
        o["log_std_init"] = args.log_std_init
    if args.learning_rate is not None:
        if not args.learning_rate > 0:
            raise BallbotError(f"--learning-rate must be positive (got {args.learning_rate})")
        o["learning_rate"] = args.learning_rate
    if getattr(args, "target_kl", None) is not None:
        if not args.target_kl > 0:
            raise BallbotError(f"--target-kl must be positive (got {args.target_kl})")
        o["target_kl"] = args.target_kl
    if getattr(args, "gamma", None) is not None:
        if not 0 < args.gamma <= 1:
            raise BallbotError(f"--gamma must be in (0, 1] (got {args.gamma})")
        o["gamma"] = args.gamma
    if o and getattr(args, "resume", False) and not getattr(args, "warm_start", None):
        raise BallbotError(
            "--resume continues with the run's own PPO settings; drop "
            + ", ".join("--" + k.replace("_", "-") for k in o)
        )
    return o


def warm_start_options(args: argparse.Namespace) -> dict | None:
    if not args.warm_start:
        if args.warm_start_iterations is not None:
            raise BallbotError("--warm-start-iterations needs --warm-start lqr")
        for name in ("critic_warmup_rollouts", "warm_start_trials", "warm_start_transient_trials", "warm_start_epochs"):
            if getattr(args, name, None) is not None:
                raise BallbotError(f"--{name.replace('_', '-')} needs --warm-start lqr")
        return None
    if args.resume:
        raise BallbotError("--warm-start starts a new run; it cannot be combined with --resume")
    o: dict = {"teacher": "lqr-static"}
    if args.warm_start_iterations is not None:
        if args.warm_start_iterations < 1:
            raise BallbotError("--warm-start-iterations must be at least 1")
        o["iterations"] = args.warm_start_iterations
    if getattr(args, "critic_warmup_rollouts", None) is not None:
        if args.critic_warmup_rollouts < 0:
            raise BallbotError("--critic-warmup-rollouts must be 0 or more")
        o["critic_warmup_rollouts"] = args.critic_warmup_rollouts
    for name, key, least in (
        ("warm_start_trials", "trials_per_level", 1),
        ("warm_start_transient_trials", "transient_trials_per_level", 0),
        ("warm_start_epochs", "epochs", 1),
    ):
        value = getattr(args, name, None)
        if value is not None:
            if value < least:
                raise BallbotError(f"--{name.replace('_', '-')} must be at least {least} (got {value})")
            o[key] = value
    return o


def check_options(args: argparse.Namespace) -> None:
    """Refuse out-of-range numbers and contradicting switches in one line, before anything is written."""
    from rl.training.ppo import OPTION_RANGES, check_ranges

    output_dir(args.out, "--out")
    check_ranges(**{name: getattr(args, name, None) for name in OPTION_RANGES})  # train() refuses --resume --force


def train_kwargs(args: argparse.Namespace) -> dict:
    """The keyword arguments of :func:`rl.training.ppo.train` for these options (``ballbot train`` and
    each run of ``ballbot sweep``); the PPO and warm-start options are checked here, in one line."""
    return dict(
        task=args.task,
        out=args.out,
        model=args.model,
        fit=args.fit,
        steps=args.steps,
        seed=args.seed,
        resume=args.resume,
        n_envs=args.envs,
        progress=not args.no_progress,
        overrides={
            **overrides_for(args.task, args.ablation, args.sigma),
            **({"settle_steps": args.settle_steps} if args.settle_steps is not None else {}),
            **({"torque_limit": args.torque_limit} if args.torque_limit is not None else {}),
        },
        ppo=ppo_overrides(args),
        checkpoint_every=args.checkpoint_every,
        free_ball=args.free_ball,
        time_limit=args.time_limit,
        warm_start=warm_start_options(args),
        force=getattr(args, "force", False),
        checkpoint_minutes=getattr(args, "checkpoint_minutes", 10.0),
        randomize_from=getattr(args, "randomize_from", None),
    )


def run(args: argparse.Namespace) -> int:
    from rl.training.ppo import train

    check_options(args)
    if not args.resume and not (args.model or args.fit):
        raise BallbotError("give --model MODEL.xml or --fit FIT.json (or --resume)")
    cfg = train(**train_kwargs(args))
    if cfg.get("interrupted"):
        it = cfg["interrupted"]
        sys.stderr.write(
            f"ballbot train: interrupted by {it['signal']} after {it['steps_done']} steps; saved policy.zip, "
            f"vecnormalize.pkl and config.json in {args.out} (--resume continues it)\n"
        )
        return int(it["exit_code"])
    s = cfg["sessions"][-1]
    print(
        f"trained {cfg['task']}: {cfg['steps_done']} steps in total, this session {s['steps']} steps in "
        f"{s['wall_s']:.0f} s ({s['steps'] / max(s['wall_s'], 1e-9):.0f} steps/s, {s['n_envs']} envs), "
        f"peak RSS {s['peak_rss_gib']:.2f} GiB"
    )
    print(f"friction randomization: {cfg['friction_randomization']}")
    if cfg.get("warm_start"):
        w = cfg["warm_start"]
        print(
            f"warm start: DAgger from the static LQR, {w['env_steps']} env steps in {w['wall_s']:.0f} s; "
            f"{cfg['env_steps_total']} env steps in total"
        )
    print(f"wrote {args.out}/policy.zip, vecnormalize.pkl, config.json, learning_curve.png")
    print(json.dumps({k: cfg["provenance"][k] for k in ("train_model", "eval_model", "fit_report")}))
    return 0
