"""PPO training with the paper's setup (stable-baselines3): models, vec envs, callbacks, provenance.

A run directory holds ``policy.zip`` (SB3 PPO), ``vecnormalize.pkl`` (observation statistics),
``config.json`` (task, env config, PPO settings, steps, wall time, peak memory, provenance:
sha256 of the training and evaluation models and of the fit report), ``progress.csv`` and
``learning_curve.png``; ``checkpoints/`` and ``tb/`` (TensorBoard) are kept there too.

Crash safety: a directory that holds a run is refused unless the run is resumed or replaced
(``force``); SIGINT and SIGTERM stop at the next environment step and save the run, marked
``interrupted`` in ``config.json``; checkpoints are written at a step and a wall-time interval,
every file by rename (a kill never leaves a half-written one), and a resume continues from the
newest checkpoint when the run was killed after it.
"""

from __future__ import annotations

import json
import math
import os
import shutil
import signal
import tempfile
import threading
import time
from collections.abc import Callable
from dataclasses import replace
from pathlib import Path
from typing import Any

import numpy as np

from model_gen import names as N
from rl.envs.config import EnvConfig
from rl.envs.env import ENV_IDS, BallbotEnv
from rl.envs.observation import obs_dim
from rl.policy.artefacts import (
    CHECKPOINT_DIR,
    CONFIG_FILE,
    LEARNING_CURVE_FILE,
    MODELS_DIR,
    MONITOR_DIR,
    NORM_FILE,
    POLICY_FILE,
    PROGRESS_FILE,
    RUN_CONTENTS,
    RUN_SCHEMA,
    TENSORBOARD_DIR,
    WARM_START_DIR,
    checkpoint_files,
    checkpoint_steps,
    load_normalization,
)
from rl.randomization import DomainRandomization, ranges_from_fit, ranges_from_robot_report
from sysid.errors import BallbotError
from sysid.provenance import now_utc, sha256_file, tool_version
from sysid.signals import StopSignals

# The paper's PPO setup (Learning Algorithm & Training Setup); the rest are SB3 defaults.
PPO_SETUP: dict[str, Any] = {
    "n_envs": 8,
    "n_steps": 2048,
    "batch_size": 512,
    "n_epochs": 10,
    "net_arch": [64, 64],
    "activation": "tanh",
    "learning_rate": 3e-4,
    "gamma": 0.99,
    "gae_lambda": 0.95,
    "clip_range": 0.2,
    "ent_coef": 0.0,
    "log_std_init": 0.0,
    "norm_reward": True,
    "target_kl": None,
}


CHECKPOINT_MINUTES = 10.0  # default wall-time interval [min] of the checkpoints (besides the step interval)
TRAIN_VJ_FILE = "train_vj.xml"  # the virtual-joint training model a run writes under models/ (no wheel delay)


class TrainError(BallbotError):
    """A training run cannot be started or resumed as asked."""


# --------------------------------------------------------------------------- run directory
def _write_atomically(path: Path, write: Callable[[Path], Any]) -> None:
    """``write(tmp)`` to a hidden file beside ``path``, flush it to disk, then rename it over ``path``."""
    tmp = path.with_name(f".{path.stem}.partial{path.suffix}")
    write(tmp)
    with tmp.open("rb") as fh:
        os.fsync(fh.fileno())
    os.replace(tmp, path)


def _write_json(path: Path, data: dict[str, Any]) -> None:
    _write_atomically(path, lambda tmp: tmp.write_text(json.dumps(data, indent=2) + "\n"))


def save_state(agent: Any, venv: Any, policy: Path, norm: Path) -> None:
    """Save the policy and the normalization statistics (normalization first; each file by rename)."""
    policy.parent.mkdir(parents=True, exist_ok=True)
    _write_atomically(norm, lambda tmp: venv.save(str(tmp)))
    _write_atomically(policy, lambda tmp: agent.save(str(tmp)))


def save_checkpoint(agent: Any, venv: Any, out: Path) -> Path:
    """Save ``checkpoints/ppo_<steps>_steps.zip`` and its normalization; returns the policy path."""
    name, norm = checkpoint_files(int(agent.num_timesteps))
    save_state(agent, venv, out / CHECKPOINT_DIR / name, out / CHECKPOINT_DIR / norm)
    return out / CHECKPOINT_DIR / name


def newest_checkpoint(out: Path) -> tuple[int, Path, Path] | None:
    """(steps, policy, normalization) of the checkpoint with the most steps that has both files."""
    steps = checkpoint_steps(out)
    if not steps:
        return None
    policy, norm = checkpoint_files(steps[-1])
    return steps[-1], out / CHECKPOINT_DIR / policy, out / CHECKPOINT_DIR / norm


def _read_config(path: Path) -> dict[str, Any] | None:
    """A run's config.json, or None when it is missing, unreadable or not a run config (no RUN_SCHEMA)."""
    try:
        cfg = json.loads(path.read_text())
    except (OSError, ValueError):
        return None
    return cfg if isinstance(cfg, dict) and cfg.get("schema") == RUN_SCHEMA else None


def run_steps(out: str | Path) -> int | None:
    """Steps done by the run in ``out`` (config or newest checkpoint, the larger); None if it holds none.

    Anything of RUN_CONTENTS in ``out`` (a policy, a config.json, progress, checkpoints, validations, ...)
    counts, so that no file is overwritten without --force; only the logs of a session that ended before
    it wrote a run (``tb/run_*`` alone) do not.
    """
    out = Path(out)
    held = [
        n
        for n in RUN_CONTENTS
        if (out / n).is_file() or ((out / n).is_dir() and any((out / n).iterdir()) and not _only_logs(out / n))
    ]
    if not held:
        return None
    cfg = _read_config(out / CONFIG_FILE)
    ckpt = newest_checkpoint(out)
    return max(int((cfg or {}).get("steps_done") or 0), ckpt[0] if ckpt else 0)


def _only_logs(d: Path) -> bool:
    """``d`` is the TensorBoard folder and holds nothing but ``run_*`` session logs."""
    return d.name == TENSORBOARD_DIR and all(p.is_dir() and p.name.startswith("run_") for p in d.iterdir())


def _clear_unfinished_logs(out: Path) -> None:
    """Remove the TensorBoard/CSV logs of a session that ended before it wrote a run (e.g. interrupted in its
    warm start), so that the new run's progress.csv holds only its own rows (``run_steps`` checked the rest)."""
    tb = out / TENSORBOARD_DIR
    if tb.is_dir() and _only_logs(tb):
        shutil.rmtree(tb)


def _adopt_staged_models(
    stage: Path, out: Path, env_cfg: EnvConfig, models: dict, keep: str | None = None
) -> tuple[EnvConfig, dict]:
    """Move the models built in ``stage`` into ``out``/models and point the config and provenance at them;
    ``keep`` (the user's --model, which may live there) is never replaced."""
    dst = out / MODELS_DIR
    dst.mkdir(parents=True, exist_ok=True)
    kept = Path(keep).resolve() if keep else None
    used = {Path(v["path"]).name for v in models.values() if isinstance(v, dict) and "path" in v}
    for f in (stage / MODELS_DIR).iterdir():
        if f.name in used and (dst / f.name).resolve() != kept:
            os.replace(f, dst / f.name)
    shutil.rmtree(stage)

    def moved(path: str | None) -> str | None:
        p = Path(path) if path else None
        return str(dst / p.name) if p is not None and p.parent == stage / MODELS_DIR else path

    models = {
        k: (dict(v, path=moved(v["path"])) if isinstance(v, dict) and "path" in v else v) for k, v in models.items()
    }
    return replace(env_cfg, model_path=moved(env_cfg.model_path)), models


def remove_run(out: Path, keep: tuple[str | None, ...] = ()) -> None:
    """Remove the run in ``out`` (RUN_CONTENTS, MONITOR_DIR, partial files); refuses to remove ``keep`` paths."""
    targets = [out / n for n in (*RUN_CONTENTS, MONITOR_DIR)] + sorted(out.glob(".*.partial.*"))
    for k in keep:
        if k and any(Path(k).resolve().is_relative_to(t.resolve()) for t in targets):
            raise TrainError(f"--force would remove {k}, which this run needs; copy it out of {out} first")
    for t in targets:
        if t.is_dir() and not t.is_symlink():
            shutil.rmtree(t)
        elif t.exists() or t.is_symlink():
            t.unlink()


SESSION_START_FILE = "start_steps.txt"  # in a session's tb/run_* folder: the step it started from


def _new_log_dir(out: Path, start_steps: int) -> Path:
    """A TensorBoard/CSV folder of this session, ``tb/run_<unix time>[_k]``, with the step it starts from."""
    base = out / TENSORBOARD_DIR / f"run_{int(time.time())}"
    d, k = base, 1
    while d.exists():
        d, k = base.with_name(f"{base.name}_{k}"), k + 1
    d.mkdir(parents=True)
    (d / SESSION_START_FILE).write_text(f"{start_steps}\n")
    return d


def _session_order(d: Path) -> tuple[int, int]:
    """Chronological order of ``tb/run_<unix time>[_k]`` folders."""
    parts = d.name.split("_")[1:] + ["0"]
    try:
        return int(parts[0]), int(parts[1])
    except ValueError:
        return 0, 0


def _forkserver_ignoring_sigint() -> None:
    """Start multiprocessing's fork server with SIGINT ignored (if it is not running yet).

    SubprocVecEnv workers are forked from it and inherit that, so a terminal Ctrl-C (sent to the
    whole process group) does not kill them before their env is built; the trainer handles it.
    """
    import multiprocessing as mp

    if "forkserver" not in mp.get_all_start_methods() or threading.current_thread() is not threading.main_thread():
        return
    from multiprocessing import forkserver

    old = signal.signal(signal.SIGINT, signal.SIG_IGN)
    try:
        forkserver.ensure_running()
    finally:
        signal.signal(signal.SIGINT, old)


# --------------------------------------------------------------------------- models
# option -> (kind, bound): "least" integers at least the bound, "positive" finite > 0, "off_or_positive" >= 0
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


def check_ranges(**values: float | None) -> None:
    """Refuse an out-of-range training option in one line (TrainError), before anything is written."""
    for name, value in values.items():
        if value is None:
            continue
        kind, bound = OPTION_RANGES[name]
        option = "--" + name.replace("_", "-")
        if kind == "least" and value < bound:
            raise TrainError(f"{option} must be at least {bound:g} (got {value})")
        if kind == "positive" and not (value > 0 and math.isfinite(value)):
            raise TrainError(f"{option} must be positive (got {value})")
        if kind == "off_or_positive" and not (value >= 0 and math.isfinite(value)):
            raise TrainError(f"{option} must be 0 (off) or positive (got {value})")


def prepare_models(out: Path, model: str | None = None, fit: str | None = None) -> dict[str, Any]:
    """Training model (virtual ball joint) and evaluation model (free ball) plus provenance.

    --fit: both generated from the fit report; the wheel Coulomb range comes from its Dc.
    --model: a model_gen robot; its twin with the other ball joint is regenerated from the
    provenance stored in the file (default parameters and the same fit reports).
    """
    import mujoco

    import model_gen
    from model_gen import RobotParams

    mdir = out / MODELS_DIR
    info: dict[str, Any] = {"fit_report": None}
    fits: list[str] = []
    friction = DomainRandomization()
    if fit:
        friction = ranges_from_fit(fit)
        fits = [fit]
        info["fit_report"] = {"path": str(fit), "sha256": sha256_file(fit)}
    elif model:
        p = Path(model)
        if not p.exists():
            raise TrainError(f"--model {p}: no such file")
        try:
            m = mujoco.MjModel.from_xml_path(str(p))
        except Exception as exc:  # mujoco raises ValueError with a multi-line message
            raise TrainError(f"--model {p}: not a loadable MJCF ({str(exc).splitlines()[0]})") from None
        prov = model_gen.read_provenance(m)
        if not prov or prov.get("kind") != "robot":
            raise TrainError(
                f"--model {p}: no model_gen robot provenance, so its training twin with the virtual "
                "ball joint cannot be built (generate it with ballbot gen, or use --fit)"
            )
        if json.loads(json.dumps(prov.get("params"))) != json.loads(json.dumps(RobotParams().to_json())):
            raise TrainError(f"--model {p}: built with non-default RobotParams; train from --fit or regenerate it")
        for r in prov.get("fit_reports", []):
            if not Path(r["path"]).exists() or sha256_file(r["path"]) != r["sha256"]:
                raise TrainError(f"--model {p}: its fit report {r['path']} is missing or changed")
            fits.append(r["path"])
        if fits:
            friction = ranges_from_fit(fits[0])
            info["fit_report"] = {"path": fits[0], "sha256": sha256_file(fits[0])}
    mdir.mkdir(parents=True, exist_ok=True)  # the sources are checked before anything is written
    train_path, _ = model_gen.generate(
        fits or None, kind="robot", virtual_joint=True, out=mdir / TRAIN_VJ_FILE, speed_seconds=0.0
    )
    if model:
        eval_path = Path(model)
        m = mujoco.MjModel.from_xml_path(str(eval_path))
        if mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_JOINT, N.VIRTUAL_BALL_JOINT) >= 0:
            train_path, eval_path = eval_path, mdir / "eval.xml"
            model_gen.generate(fits or None, kind="robot", virtual_joint=False, out=eval_path, speed_seconds=0.0)
    else:
        eval_path, _ = model_gen.generate(
            fits or None, kind="robot", virtual_joint=False, out=mdir / "eval.xml", speed_seconds=0.0
        )
    info.update(
        train_model={"path": str(train_path), "sha256": sha256_file(train_path)},
        eval_model={"path": str(eval_path), "sha256": sha256_file(eval_path)},
        friction=friction,
    )
    return info


# --------------------------------------------------------------------------- env factory (picklable)
class EnvFactory:
    """Builds one Monitor-wrapped BallbotEnv in a worker (SubprocVecEnv pickles this).

    ``ignore_signals`` (SubprocVecEnv workers): the worker ignores SIGINT and SIGTERM, so that
    a Ctrl-C to the process group or a SIGTERM to all processes reaches only the trainer, which
    saves the run and then closes its workers.
    """

    def __init__(
        self, cfg: dict[str, Any], seed: int, log_file: str | None = None, ignore_signals: bool = False
    ) -> None:
        self.cfg, self.seed, self.log_file, self.ignore_signals = cfg, seed, log_file, ignore_signals

    def __call__(self):
        if self.ignore_signals:
            signal.signal(signal.SIGINT, signal.SIG_IGN)
            signal.signal(signal.SIGTERM, signal.SIG_IGN)
        os.environ.setdefault("OMP_NUM_THREADS", "1")
        from stable_baselines3.common.monitor import Monitor

        cfg = EnvConfig.from_json(self.cfg)
        env = BallbotEnv(cfg.task, cfg)
        env.reset(seed=self.seed)
        env.action_space.seed(self.seed)
        return Monitor(env, self.log_file)


def make_vec_env(cfg: EnvConfig, n_envs: int, seed: int, log_dir: Path | None, subproc: bool = True):
    from stable_baselines3.common.vec_env import DummyVecEnv, SubprocVecEnv

    subproc = subproc and n_envs > 1
    fns = [
        EnvFactory(cfg.to_json(), seed + 1000 * k, str(log_dir / f"monitor_{k}") if log_dir else None, subproc)
        for k in range(n_envs)
    ]
    if not subproc:
        return DummyVecEnv(fns)
    _forkserver_ignoring_sigint()
    return SubprocVecEnv(fns)


# --------------------------------------------------------------------------- memory and callbacks
def _rss_kb(pid: int) -> int:
    try:
        for line in Path(f"/proc/{pid}/status").read_text().splitlines():
            if line.startswith("VmRSS:"):
                return int(line.split()[1])
    except OSError:
        pass
    return 0


class PeakMemory(threading.Thread):
    """Samples the summed RSS of this process and its children every second (Linux /proc)."""

    def __init__(self) -> None:
        super().__init__(daemon=True)
        self.peak_kb = 0
        self._halt = threading.Event()  # not ``_stop``: that is Thread._stop(), which a fork calls

    @staticmethod
    def descendants(pid: int) -> list[int]:
        """All processes below ``pid`` (SubprocVecEnv workers hang below a forkserver child)."""
        parent: dict[int, int] = {}
        for p in Path("/proc").iterdir():
            if p.name.isdigit():
                try:
                    parent[int(p.name)] = int((p / "stat").read_text().rsplit(")", 1)[1].split()[1])
                except (OSError, IndexError, ValueError):
                    pass
        out, todo = [], [pid]
        while todo:
            q = todo.pop()
            kids = [c for c, pp in parent.items() if pp == q]
            out += kids
            todo += kids
        return out

    def run(self) -> None:
        me = os.getpid()
        while not self._halt.wait(1.0):
            self.peak_kb = max(self.peak_kb, _rss_kb(me) + sum(_rss_kb(c) for c in self.descendants(me)))

    def stop(self) -> float:
        self._halt.set()
        return self.peak_kb / 1024**2  # GiB


def _callbacks(
    out: Path,
    n_envs: int,
    checkpoint_every: int,
    progress: bool,
    time_limit: float | None = None,
    freeze_actor_rollouts: int = 0,
    checkpoint_minutes: float | None = None,
    stop: StopSignals | None = None,
):
    from stable_baselines3.common.callbacks import BaseCallback, CallbackList, ProgressBarCallback

    class RewardTerms(BaseCallback):
        """Logs the mean of every named reward term over each rollout (reward_terms/<name>)."""

        def _on_rollout_start(self) -> None:
            self.sums: dict[str, float] = {}
            self.count = 0

        def _on_step(self) -> bool:
            for info in self.locals.get("infos", []):
                for k, v in info.get("reward_terms", {}).items():
                    self.sums[k] = self.sums.get(k, 0.0) + float(v)
                self.count += 1
            return True

        def _on_rollout_end(self) -> None:
            for k, v in self.sums.items():
                self.logger.record(f"reward_terms/{k}", v / max(1, self.count))

    class TimeLimit(BaseCallback):
        """Stops learning after ``time_limit`` seconds of wall time (the run is then saved as usual)."""

        def _on_training_start(self) -> None:
            self.t0 = time.perf_counter()

        def _on_step(self) -> bool:
            return time_limit is None or time.perf_counter() - self.t0 < time_limit

    class Checkpoints(BaseCallback):
        """Saves ``checkpoints/ppo_<steps>_steps.zip`` (and its normalization) at every multiple of
        ``checkpoint_every`` steps and after ``checkpoint_minutes`` [min] without a checkpoint."""

        def _on_training_start(self) -> None:
            self._schedule()

        def _schedule(self) -> None:
            self.next_steps = (int(self.model.num_timesteps) // checkpoint_every + 1) * checkpoint_every
            self.t_last = time.monotonic()

        def _on_step(self) -> bool:
            late = checkpoint_minutes and time.monotonic() - self.t_last >= 60.0 * checkpoint_minutes
            if self.model.num_timesteps >= self.next_steps or late:
                save_checkpoint(self.model, self.model.get_vec_normalize_env(), out)
                self._schedule()
            return True

    class Stop(BaseCallback):
        """Ends learning at the next environment step once a stop signal has come."""

        def _on_step(self) -> bool:
            return stop is None or stop.signum is None

    class CriticWarmup(BaseCallback):
        """Keeps the (imitation-initialized) actor fixed for the first rollouts so that the
        fresh critic learns the actor's values before policy gradients use them."""

        def _on_training_start(self) -> None:
            from rl.training.imitation import actor_parameters

            self.params, self.rollouts = actor_parameters(self.model), 0
            for q in self.params:
                q.requires_grad_(freeze_actor_rollouts <= 0)

        def _on_rollout_start(self) -> None:
            self.rollouts += 1
            if self.rollouts == freeze_actor_rollouts + 1:
                for q in self.params:
                    q.requires_grad_(True)

        def _on_step(self) -> bool:
            return True

    cbs = [RewardTerms(), TimeLimit(), Stop(), Checkpoints()]
    if freeze_actor_rollouts > 0:
        cbs.append(CriticWarmup())
    if progress:
        cbs.append(ProgressBarCallback())
    return CallbackList(cbs)


# --------------------------------------------------------------------------- training
def train(
    task: str,
    out: str | Path,
    model: str | None = None,
    fit: str | None = None,
    steps: int = 4_000_000,
    seed: int = 0,
    resume: bool = False,
    n_envs: int | None = None,
    progress: bool = True,
    overrides: dict[str, Any] | None = None,
    ppo: dict[str, Any] | None = None,
    checkpoint_every: int = 200_000,
    subproc: bool = True,
    time_limit: float | None = None,
    warm_start: dict[str, Any] | None = None,
    free_ball: bool = False,
    force: bool = False,
    checkpoint_minutes: float | None = CHECKPOINT_MINUTES,
    friction_ranges: dict[str, tuple[float, float] | None] | None = None,
    randomize_from: str | Path | None = None,
) -> dict[str, Any]:
    """Train (or resume) PPO on ``task``; returns the saved config dict.

    ``randomize_from`` (new runs only): a robot diagnosis report whose confidence intervals set the
    friction ranges (``rl.randomization.ranges_from_robot_report``, the others keep the run's), for PPO
    and, with a ``warm_start``, for every imitation trial too.

    ``friction_ranges`` (new runs only; ``ballbot sweep``): :class:`DomainRandomization` fields
    (``floor_slide``, ``wheel_coulomb``, ``torsion``) that replace those of the run's ranges (the
    fit report's or the paper's); the others stay, and the friction source says which were replaced.

    ``free_ball`` (new runs only): PPO steps the evaluation model (free ball) instead of its
    virtual-joint twin; meant for fine-tuning a warm start (the paper needs the virtual joint
    for exploration from a random policy). Recorded as ``train_model_kind`` in the config.

    ``steps`` is the total of PPO steps; ``time_limit`` [s] stops this session early (saved as
    usual). ``warm_start`` (new runs only, see :data:`WARM_START` for the keys) first imitates
    the static LQR teacher (rl.imitation); its environment steps are recorded separately.

    A new run refuses a directory that holds one unless ``force`` (the old run is then removed
    once the inputs are checked). Checkpoints: every ``checkpoint_every`` steps and after
    ``checkpoint_minutes`` [min] of wall time without one (None or 0: no time checkpoints).
    SIGINT/SIGTERM during PPO stop at the next step; the run is saved as usual and the config's
    ``interrupted`` says by which signal (``{"signal", "exit_code", "steps_done"}``, else None).
    ``resume`` continues from the newest checkpoint when it is ahead of ``policy.zip``.
    """
    import torch
    from stable_baselines3 import PPO
    from stable_baselines3.common.logger import configure
    from stable_baselines3.common.vec_env import VecNormalize

    if task not in ENV_IDS:
        raise TrainError(f"unknown task {task!r} (velocity or station)")
    check_ranges(
        steps=steps,
        envs=n_envs,
        checkpoint_every=checkpoint_every,
        checkpoint_minutes=checkpoint_minutes,
        time_limit=time_limit,
    )
    if resume and force:
        raise TrainError("--resume continues the run in --out and --force replaces it; give one of them")
    if resume and free_ball:
        raise TrainError("--free-ball chooses the training model of a new run; --resume keeps the run's own")
    if resume and (friction_ranges or randomize_from):
        raise TrainError("friction ranges choose the randomization of a new run; --resume keeps the run's own")
    if randomize_from is not None and not Path(randomize_from).is_file():
        raise TrainError(f"--randomize-from {randomize_from}: no such file")
    unknown = set(friction_ranges or {}) - {"floor_slide", "wheel_coulomb", "torsion"}
    if unknown:
        raise TrainError(f"unknown friction range {sorted(unknown)[0]!r} (floor_slide, wheel_coulomb, torsion)")
    out = Path(out)
    if out.exists() and not out.is_dir():
        raise TrainError(f"--out {out} is not a directory")
    setup = {**PPO_SETUP, **(ppo or {})}
    if n_envs:
        setup["n_envs"] = n_envs
    cfg_path = out / CONFIG_FILE
    prev: dict[str, Any] | None = None
    held: int | None = None  # steps of the run that --force replaces
    policy_path, norm_path, resumed_from = out / POLICY_FILE, out / NORM_FILE, None
    seed_offset = 0  # env seeds of a resumed session start at seed + its first step
    if resume:
        prev = _read_config(cfg_path) if cfg_path.exists() else None
        if cfg_path.exists() and prev is None:
            raise TrainError(f"--resume: {cfg_path} is not a ballbot train config (JSON with schema {RUN_SCHEMA})")
        ckpt = newest_checkpoint(out)
        have_policy = policy_path.exists() and norm_path.exists()
        if prev is None or not (have_policy or ckpt):
            raise TrainError(f"--resume: {out} has no {POLICY_FILE}, {NORM_FILE} and {CONFIG_FILE} to resume from")
        if ckpt and (not have_policy or ckpt[0] > int(prev.get("steps_done") or 0)):  # killed after a checkpoint
            policy_path, norm_path = ckpt[1], ckpt[2]
            resumed_from = f"{CHECKPOINT_DIR}/{ckpt[1].name}"
        seed_offset = ckpt[0] if resumed_from else int(prev.get("steps_done") or 0)
        if prev["task"] != task:
            raise TrainError(f"--resume: {out} holds a {prev['task']} policy, not {task}")
        if "torque_limit" in (overrides or {}) and overrides["torque_limit"] != prev["env"].get("torque_limit"):
            raise TrainError(
                f"--resume keeps the run's action scale (torque limit {prev['env'].get('torque_limit')}); "
                "drop --torque-limit"
            )
        env_cfg = replace(EnvConfig.from_json(prev["env"]), **(overrides or {})).resolved()  # e.g. a sigma curriculum
        models = prev["provenance"]
        setup = {**prev["ppo"], **({"n_envs": n_envs} if n_envs else {})}
    else:
        if not model and not fit:
            raise TrainError("give --model MODEL.xml or --fit FIT.json")
        held = run_steps(out)
        if held is not None and not force:
            raise TrainError(f"{out} holds a run ({held} steps); use --resume to continue it or --force to replace it")
    n = int(setup["n_envs"])
    if int(setup["n_steps"]) < 1 or int(setup["n_steps"]) * n < 2:
        raise TrainError(
            f"--n-steps must be at least 1 and --n-steps x --envs at least 2 (got {setup['n_steps']} x {n})"
        )
    stage: Path | None = None
    try:
        if not resume:
            if held is not None:  # --force: build the new models beside the old run, intact until all checks pass
                out.mkdir(parents=True, exist_ok=True)
                stage = Path(tempfile.mkdtemp(prefix=".models-staged-", dir=out))
            info = prepare_models(stage or out, model, fit)  # checks the sources, then writes the models
            train_model = info["eval_model" if free_ball else "train_model"]["path"]
            if randomize_from is not None:
                info["friction"] = ranges_from_robot_report(randomize_from, prior=info["friction"])
            if friction_ranges:
                fr = info["friction"]
                given = ", ".join(f"{k} {list(v) if v else 'off'}" for k, v in friction_ranges.items())
                info["friction"] = replace(
                    fr,
                    **{k: (tuple(float(x) for x in v) if v else None) for k, v in friction_ranges.items()},
                    source=f"{fr.source}; replaced: {given}",
                )
            env_cfg = replace(
                EnvConfig(task=task, model_path=train_model, friction=info["friction"]), **(overrides or {})
            ).resolved()
            models = {k: info[k] for k in ("train_model", "eval_model", "fit_report")}
            _check_randomization(env_cfg.friction, {train_model, models["eval_model"]["path"]})
        torch.set_num_threads(1)
        tau_max = BallbotEnv(task, env_cfg).tau_max  # a torque limit beyond the motors' fails here, in one line
        if held is not None:  # --force, the inputs checked: the old run goes before the new one writes anything
            remove_run(out, keep=(model, fit))
            env_cfg, models = _adopt_staged_models(stage, out, env_cfg, models, keep=model)
    except BaseException:
        if stage is not None:
            shutil.rmtree(stage, ignore_errors=True)
        raise
    if held is None and not resume:
        _clear_unfinished_logs(out)
    mon = out / MONITOR_DIR
    mon.mkdir(parents=True, exist_ok=True)
    venv = make_vec_env(env_cfg, n, seed + seed_offset, mon, subproc)
    if resume:
        norm = load_normalization(norm_path)  # VecNormalize.load, also for files of earlier releases
        norm.set_venv(venv)
        venv = norm
        venv.training = True
        agent = PPO.load(str(policy_path), env=venv, device="cpu")
    else:
        venv = VecNormalize(venv, norm_obs=True, norm_reward=bool(setup["norm_reward"]), gamma=setup["gamma"])
        agent = PPO(
            "MlpPolicy",
            venv,
            n_steps=setup["n_steps"],
            batch_size=setup["batch_size"],
            n_epochs=setup["n_epochs"],
            learning_rate=setup["learning_rate"],
            gamma=setup["gamma"],
            gae_lambda=setup["gae_lambda"],
            clip_range=setup["clip_range"],
            ent_coef=setup["ent_coef"],
            target_kl=setup.get("target_kl"),
            policy_kwargs=dict(
                net_arch=dict(pi=list(setup["net_arch"]), vf=list(setup["net_arch"])),
                activation_fn=torch.nn.Tanh,
                log_std_init=setup["log_std_init"],
            ),
            seed=seed,
            device="cpu",
            verbose=0,
        )
    fmt = ["csv"]
    try:
        import tensorboard  # noqa: F401

        fmt.append("tensorboard")
    except ImportError:
        pass
    agent.set_logger(configure(str(_new_log_dir(out, int(agent.num_timesteps))), fmt))
    ws_record = prev.get("warm_start") if prev else None
    if warm_start and not resume:
        ws_record = _warm_start(
            agent,
            venv,
            task,
            models["eval_model"]["path"],
            tau_max,
            {**WARM_START, **warm_start, "randomized": randomize_from is not None and env_cfg.friction is not None},
            progress,
            env_cfg,
        )

    def make_config(
        steps_done: int, wall_s: float, sessions: list[dict[str, Any]], interrupted: dict[str, Any] | None = None
    ) -> dict[str, Any]:
        return {
            "schema": RUN_SCHEMA,
            "task": task,
            "env_id": ENV_IDS[task],
            "obs_dim": obs_dim(task, env_cfg.arm_obs),
            "action_dim": 3,
            "env": env_cfg.to_json(),
            "train_model_kind": (
                "free ball (evaluation model)"
                if env_cfg.model_path == models["eval_model"]["path"]
                else "virtual joint"
            ),
            "torque_limit": tau_max,
            "ppo": setup,
            "seed": seed,
            "steps_done": steps_done,
            "wall_s": wall_s,
            "sessions": sessions,
            "warm_start": ws_record,
            "env_steps_total": steps_done + (ws_record["env_steps"] if ws_record else 0),
            "friction_randomization": env_cfg.friction.source if env_cfg.friction else "off",
            "provenance": models,
            "tool": tool_version(),
            "library_versions": _versions(),
            "interrupted": interrupted,
        }

    if not resume:  # written now so that checkpoints are usable with it before the run ends
        _write_json(cfg_path, make_config(0, 0.0, []))
        if ws_record:  # the imitation-only policy, evaluable on its own (ballbot eval --controller DIR/warm_start)
            wdir = out / WARM_START_DIR
            wdir.mkdir(exist_ok=True)
            agent.save(str(wdir / POLICY_FILE))
            venv.save(str(wdir / NORM_FILE))
            (wdir / CONFIG_FILE).write_text(json.dumps(make_config(0, 0.0, []), indent=2) + "\n")
    freeze = 0
    if ws_record and int(agent.num_timesteps) == 0:
        freeze = int(ws_record.get("critic_warmup_rollouts", 0))
    start_steps = int(agent.num_timesteps)
    remaining = steps - start_steps
    mem = PeakMemory()
    mem.start()
    t0 = time.perf_counter()
    with StopSignals() as stop:
        try:
            if remaining > 0:
                agent.learn(
                    total_timesteps=remaining,
                    callback=_callbacks(
                        out, n, checkpoint_every, progress, time_limit, freeze, checkpoint_minutes, stop
                    ),
                    reset_num_timesteps=not resume,
                    progress_bar=False,
                )
        except Exception:
            if stop.signum is None:  # a crash: keep what was learnt as a checkpoint (--resume continues from it)
                mem.stop()
                try:
                    if all(bool(torch.isfinite(q).all()) for q in agent.policy.parameters()):
                        save_checkpoint(agent, venv, out)
                except Exception:  # the error that stopped training is the one to report
                    pass
                raise
            # a worker ended after the stop signal; the policy and statistics live here, so save them
        wall = time.perf_counter() - t0
        peak = mem.stop()
        save_state(agent, venv, out / POLICY_FILE, out / NORM_FILE)
        done = int(agent.num_timesteps)
        interrupted = (
            {"signal": stop.name, "exit_code": 128 + stop.signum, "steps_done": done, "time": now_utc()}
            if stop.signum is not None
            else None
        )
        config = make_config(
            done,
            (prev["wall_s"] if prev else 0.0) + wall,
            (prev.get("sessions", []) if prev else [])
            + [
                {
                    "time": now_utc(),
                    "steps": done - start_steps,
                    "wall_s": wall,
                    "peak_rss_gib": peak,
                    "time_limit_s": time_limit,
                    "n_envs": n,
                    "cpus": os.cpu_count(),
                    "env_overrides": {
                        k: (v if not hasattr(v, "__dataclass_fields__") else str(v))
                        for k, v in (overrides or {}).items()
                    },
                    "resumed_from": resumed_from or (POLICY_FILE if resume else None),
                    "interrupted": stop.name,
                }
            ],
            interrupted,
        )
        _write_json(cfg_path, config)
        try:
            venv.close()
        except (OSError, EOFError):  # a worker that already ended
            pass
        plot_learning_curve(collect_progress(out), out / LEARNING_CURVE_FILE, f"PPO {task}")
    return config


def _check_randomization(dr: DomainRandomization | None, model_paths: set[str]) -> None:
    """TrainError in one line when a model the run steps cannot take the randomization (a wheel delay)."""
    import mujoco

    from rl.randomization import RandomizationError, check_randomization

    for path in sorted(model_paths):
        try:
            check_randomization(mujoco.MjModel.from_xml_path(str(path)), dr, Path(path).name)
        except RandomizationError as exc:
            no_buffer = dr and dr.wheel_delay and Path(path).name == TRAIN_VJ_FILE
            hint = " (the virtual-joint training twin has no wheel delay: --free-ball)" if no_buffer else ""
            raise TrainError(f"{exc}{hint}") from None


# ``--warm-start lqr``: DAgger from the memoryless LQR (rl.imitation) before PPO.
# The DAgger defaults are those of the shipped policies (docs/rl.md, "Warm start").
WARM_START: dict[str, Any] = {
    "teacher": "lqr-static",
    "iterations": 6,
    "trials_per_level": 12,
    "levels": [1, 2, 3, 4],
    "horizon": 1000,
    "critic_warmup_rollouts": 3,
    "transient_trials_per_level": 36,
    "transient_horizon": 150,
    "epochs": 40,
}
WARM_START_LOG_STD = -2.3  # initial log std after a warm start unless --log-std-init says otherwise (sigma 0.1)


def _warm_start(
    agent: Any,
    venv: Any,
    task: str,
    eval_model: str,
    tau: float,
    opts: dict[str, Any],
    progress: bool,
    env_cfg: EnvConfig,
) -> dict[str, Any]:
    """Imitate the static LQR of ``eval_model`` and load the result into ``agent`` and ``venv``."""
    import mujoco

    from rl.benchmark.evaluate import teacher_factory
    from rl.control.lqr import teacher_q
    from rl.training.imitation import DAGGER_SEED, dagger, load_into_ppo

    if opts["teacher"] != "lqr-static":
        raise TrainError(f"unknown warm-start teacher {opts['teacher']!r} (lqr-static)")
    m = mujoco.MjModel.from_xml_path(str(eval_model))
    teacher = teacher_factory(m, task, model_path=eval_model)
    log = (lambda line: print(line, flush=True)) if progress else None
    ws = dagger(
        task,
        eval_model,
        teacher,
        tau,
        iterations=int(opts["iterations"]),
        trials_per_level=int(opts["trials_per_level"]),
        levels=tuple(opts["levels"]),
        horizon=opts.get("horizon"),
        progress=progress,
        log=log,
        arm_obs=env_cfg.arm_obs,
        gyro_noise=env_cfg.gyro_noise,
        epochs=int(opts["epochs"]),
        transient_trials_per_level=int(opts["transient_trials_per_level"]),
        transient_horizon=int(opts["transient_horizon"]),
        randomization=env_cfg.friction if opts.get("randomized") else None,
    )
    load_into_ppo(agent, ws, venv)
    return {
        **opts,
        **ws.record(),
        "seed": DAGGER_SEED,
        "model": str(eval_model),
        "teacher_q": teacher_q(task),
        "teacher_gains": [list(r) for r in teacher.K],
        "teacher_options": {k: (v.to_json() if hasattr(v, "to_json") else v) for k, v in teacher.options},
    }


def _versions() -> dict[str, str]:
    from importlib import metadata

    return {p: metadata.version(p) for p in ("stable-baselines3", "gymnasium", "mujoco", "torch")}


def collect_progress(out: Path) -> list[dict[str, float]]:
    """(timesteps, ep_rew_mean, ep_len_mean, time) rows from every session's progress.csv, merged.

    A session that started from an earlier step than the one before it reached (a resume from a
    checkpoint after a kill) drops the rows of that abandoned stretch.
    """
    import csv

    rows: list[dict[str, float]] = []
    for d in sorted((out / TENSORBOARD_DIR).glob("run_*"), key=_session_order):
        try:
            start = float((d / SESSION_START_FILE).read_text())
            rows = [r for r in rows if r["timesteps"] <= start]
        except (OSError, ValueError):  # sessions logged before the start file existed
            pass
        f = d / PROGRESS_FILE
        if not f.is_file():
            continue
        with f.open() as fh:
            for r in csv.DictReader(fh):
                try:
                    row = {
                        "timesteps": float(r["time/total_timesteps"]),
                        "ep_rew_mean": float(r.get("rollout/ep_rew_mean") or "nan"),
                        "ep_len_mean": float(r.get("rollout/ep_len_mean") or "nan"),
                        "time_elapsed": float(r.get("time/time_elapsed") or "nan"),
                    }
                    row.update({k: float(v) for k, v in r.items() if k.startswith("reward_terms/") and v})
                    rows.append(row)
                except (KeyError, ValueError):
                    continue
    rows.sort(key=lambda r: r["timesteps"])
    if rows:
        text = "timesteps,ep_rew_mean,ep_len_mean,time_elapsed\n" + "".join(
            f"{r['timesteps']:.0f},{r['ep_rew_mean']:.4f},{r['ep_len_mean']:.1f},{r['time_elapsed']:.1f}\n"
            for r in rows
        )
        _write_atomically(out / PROGRESS_FILE, lambda tmp: tmp.write_text(text))
    return rows


def plot_learning_curve(rows: list[dict[str, float]], path: Path, title: str) -> Path | None:
    """Mean episode reward and length against environment steps."""
    if not rows:
        return None
    from sysid.output import pyplot

    plt = pyplot()

    t = np.array([r["timesteps"] for r in rows])
    terms = sorted({k for r in rows for k in r if k.startswith("reward_terms/")})
    fig, ax = plt.subplots(1, 3 if terms else 2, figsize=(15 if terms else 10, 3.5))
    ax[0].plot(t, [r["ep_rew_mean"] for r in rows])
    ax[0].set(xlabel="environment steps", ylabel="mean episode reward", title=title)
    ax[1].plot(t, [r["ep_len_mean"] for r in rows])
    ax[1].set(xlabel="environment steps", ylabel="mean episode length [steps]", title="episode length")
    for k in terms:  # weighted per-step means over each rollout
        ax[2].plot(t, [r.get(k, np.nan) for r in rows], label=k.split("/", 1)[1])
    if terms:
        ax[2].set(xlabel="environment steps", ylabel="weighted term per step", title="reward terms")
        ax[2].legend(fontsize=7, ncol=2)
    for a in ax:
        a.grid(alpha=0.3)
    fig.tight_layout()
    fig.savefig(path, dpi=100)
    plt.close(fig)
    return path
