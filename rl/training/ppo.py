"""PPO training with the paper's setup (stable-baselines3): models, vec envs, callbacks, provenance.

:func:`train` trains one run as a :class:`rl.training.config.TrainConfig` says.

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
import os
import shutil
import signal
import tempfile
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass, replace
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
from rl.training.config import PAPER_N_ENVS, TrainConfig, TrainError
from sysid.provenance import now_utc, sha256_file, tool_version
from sysid.signals import StopSignals

TRAIN_VJ_FILE = "train_vj.xml"  # the virtual-joint training model a run writes under models/ (no wheel delay)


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


def _callbacks(config: TrainConfig, freeze_actor_rollouts: int = 0, stop: StopSignals | None = None):
    """Reward-term logging, the time limit, stop signals and checkpoints of ``config``; the critic warm-up
    (the actor kept for ``freeze_actor_rollouts`` rollouts) and the progress bar where asked."""
    from stable_baselines3.common.callbacks import BaseCallback, CallbackList, ProgressBarCallback

    out, time_limit = config.out, config.session.time_limit
    checkpoint_every, checkpoint_minutes = config.checkpoints.every, config.checkpoints.minutes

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
    if config.session.progress:
        cbs.append(ProgressBarCallback())
    return CallbackList(cbs)


# --------------------------------------------------------------------------- training
@dataclass
class _Run:
    """What a session trains: the run it continues (resume) or replaces (force), its env config and models."""

    setup: dict[str, Any]  # the PPO settings, config.json's "ppo" (a resumed run's own, n_envs of this session)
    prev: dict[str, Any] | None = None  # config.json of the run that is resumed
    held: int | None = None  # steps of the run that --force replaces
    policy: Path | None = None  # policy and normalization a resume starts from (policy.zip or a newer checkpoint)
    norm: Path | None = None
    resumed_from: str | None = None  # the checkpoint resumed from, when it is ahead of policy.zip
    seed_offset: int = 0  # env seeds of a resumed session start at seed + its first step
    env_cfg: EnvConfig | None = None
    models: dict[str, Any] | None = None  # provenance: training and evaluation models and fit report
    tau_max: float = 0.0  # wheel torque [N m] of action 1
    warm_start: dict[str, Any] | None = None  # the warm start's record (config.json "warm_start")

    @property
    def n_envs(self) -> int:
        return int(self.setup["n_envs"])


def train(config: TrainConfig) -> dict[str, Any]:
    """Train (or resume) PPO as ``config`` says (see :class:`TrainConfig`); returns the saved config dict.

    A new run refuses a directory that holds one unless ``config.force`` (the old run is then removed
    once the inputs are checked). Checkpoints: every ``checkpoints.every`` steps and after
    ``checkpoints.minutes`` [min] of wall time without one. ``session.time_limit`` [s] stops this
    session early (saved as usual); SIGINT/SIGTERM during PPO stop at the next step, the run is saved
    as usual and the config's ``interrupted`` says by which signal (``{"signal", "exit_code",
    "steps_done"}``, else None). A resume continues from the newest checkpoint when it is ahead of
    ``policy.zip``. A ``warm_start`` first imitates the static LQR teacher (rl.training.imitation);
    its environment steps are recorded separately. ``models.free_ball`` is recorded as
    ``train_model_kind``.
    """
    config.check()
    run = _resumed_run(config) if config.resume else _new_run(config)
    n_steps = run.setup["n_steps"]
    if int(n_steps) < 1 or int(n_steps) * run.n_envs < 2:
        raise TrainError(
            f"--n-steps must be at least 1 and --n-steps x --envs at least 2 (got {n_steps} x {run.n_envs})"
        )
    _prepare_models_and_env(config, run)
    out = config.out
    if run.held is None and not config.resume:
        _clear_unfinished_logs(out)
    mon = out / MONITOR_DIR
    mon.mkdir(parents=True, exist_ok=True)
    venv = make_vec_env(run.env_cfg, run.n_envs, config.seed + run.seed_offset, mon, config.session.subproc)
    agent, venv = _make_agent(config, run, venv)
    agent.set_logger(_session_logger(out, int(agent.num_timesteps)))
    run.warm_start = run.prev.get("warm_start") if run.prev else None
    if config.warm_start and not config.resume:
        run.warm_start = _warm_start(agent, venv, config, run)
    if not config.resume:  # written now so that checkpoints are usable with it before the run ends
        _write_json(out / CONFIG_FILE, _run_record(config, run, 0, 0.0, []))
        if run.warm_start:  # the imitation-only policy, evaluable on its own (ballbot eval --controller DIR/warm_start)
            wdir = out / WARM_START_DIR
            wdir.mkdir(exist_ok=True)
            agent.save(str(wdir / POLICY_FILE))
            venv.save(str(wdir / NORM_FILE))
            (wdir / CONFIG_FILE).write_text(json.dumps(_run_record(config, run, 0, 0.0, []), indent=2) + "\n")
    return _learn(config, run, agent, venv)


def _resumed_run(config: TrainConfig) -> _Run:
    """The run in ``config.out`` that ``--resume`` continues, with its own env config, models and PPO setup."""
    out = config.out
    cfg_path, policy, norm = out / CONFIG_FILE, out / POLICY_FILE, out / NORM_FILE
    prev = _read_config(cfg_path) if cfg_path.exists() else None
    if cfg_path.exists() and prev is None:
        raise TrainError(f"--resume: {cfg_path} is not a ballbot train config (JSON with schema {RUN_SCHEMA})")
    ckpt = newest_checkpoint(out)
    have_policy = policy.exists() and norm.exists()
    if prev is None or not (have_policy or ckpt):
        raise TrainError(f"--resume: {out} has no {POLICY_FILE}, {NORM_FILE} and {CONFIG_FILE} to resume from")
    resumed_from = None
    if ckpt and (not have_policy or ckpt[0] > int(prev.get("steps_done") or 0)):  # killed after a checkpoint
        policy, norm = ckpt[1], ckpt[2]
        resumed_from = f"{CHECKPOINT_DIR}/{ckpt[1].name}"
    seed_offset = ckpt[0] if resumed_from else int(prev.get("steps_done") or 0)
    if prev["task"] != config.task:
        raise TrainError(f"--resume: {out} holds a {prev['task']} policy, not {config.task}")
    overrides = config.env.overrides
    if "torque_limit" in overrides and overrides["torque_limit"] != prev["env"].get("torque_limit"):
        raise TrainError(
            f"--resume keeps the run's action scale (torque limit {prev['env'].get('torque_limit')}); "
            "drop --torque-limit"
        )
    env_cfg = replace(EnvConfig.from_json(prev["env"]), **overrides).resolved()  # e.g. a sigma curriculum
    n_envs = config.session.n_envs
    return _Run(
        setup={**prev["ppo"], **({"n_envs": n_envs} if n_envs else {})},
        prev=prev,
        policy=policy,
        norm=norm,
        resumed_from=resumed_from,
        seed_offset=seed_offset,
        env_cfg=env_cfg,
        models=prev["provenance"],
    )


def _new_run(config: TrainConfig) -> _Run:
    """A new run in ``config.out``: refused where a run is unless ``force`` replaces it."""
    if not config.models.model and not config.models.fit:
        raise TrainError("give --model MODEL.xml or --fit FIT.json")
    held = run_steps(config.out)
    if held is not None and not config.force:
        raise TrainError(
            f"{config.out} holds a run ({held} steps); use --resume to continue it or --force to replace it"
        )
    return _Run(setup=config.ppo.to_json(config.session.n_envs or PAPER_N_ENVS), held=held)


def _prepare_models_and_env(config: TrainConfig, run: _Run) -> None:
    """A new run's models and env config, and the torque limit, all checked; then ``--force`` removes the old run.

    With ``--force`` the new models are built beside the old run, which stays intact until all checks pass.
    """
    import torch

    out = config.out
    stage: Path | None = None
    try:
        if not config.resume:
            if run.held is not None:
                out.mkdir(parents=True, exist_ok=True)
                stage = Path(tempfile.mkdtemp(prefix=".models-staged-", dir=out))
            run.env_cfg, run.models = _new_env(config, stage or out)  # checks the sources, then writes the models
        torch.set_num_threads(1)
        run.tau_max = BallbotEnv(config.task, run.env_cfg).tau_max  # a torque limit beyond the motors' fails here
        if run.held is not None:  # the inputs checked: the old run goes before the new one writes anything
            model = config.models.model
            remove_run(out, keep=(model, config.models.fit))
            run.env_cfg, run.models = _adopt_staged_models(stage, out, run.env_cfg, run.models, keep=model)
    except BaseException:
        if stage is not None:
            shutil.rmtree(stage, ignore_errors=True)
        raise


def _new_env(config: TrainConfig, where: Path) -> tuple[EnvConfig, dict[str, Any]]:
    """(env config, model provenance) of a new run, its models written under ``where``/models."""
    info = prepare_models(where, config.models.model, config.models.fit)
    train_model = info["eval_model" if config.models.free_ball else "train_model"]["path"]
    env = config.env
    if env.randomize_from is not None:
        info["friction"] = ranges_from_robot_report(env.randomize_from, prior=info["friction"])
    if env.friction_ranges:
        fr = info["friction"]
        given = ", ".join(f"{k} {list(v) if v else 'off'}" for k, v in env.friction_ranges.items())
        info["friction"] = replace(
            fr,
            **{k: (tuple(float(x) for x in v) if v else None) for k, v in env.friction_ranges.items()},
            source=f"{fr.source}; replaced: {given}",
        )
    env_cfg = replace(
        EnvConfig(task=config.task, model_path=train_model, friction=info["friction"]), **env.overrides
    ).resolved()
    models = {k: info[k] for k in ("train_model", "eval_model", "fit_report")}
    _check_randomization(env_cfg.friction, {train_model, models["eval_model"]["path"]})
    return env_cfg, models


def _make_agent(config: TrainConfig, run: _Run, venv: Any) -> tuple[Any, Any]:
    """(PPO agent, VecNormalize): a resumed run's loaded from its policy and statistics, a new one built."""
    import torch
    from stable_baselines3 import PPO
    from stable_baselines3.common.vec_env import VecNormalize

    if config.resume:
        norm = load_normalization(run.norm)  # VecNormalize.load, also for files of earlier releases
        norm.set_venv(venv)
        norm.training = True
        return PPO.load(str(run.policy), env=norm, device="cpu"), norm
    ppo = config.ppo
    venv = VecNormalize(venv, norm_obs=True, norm_reward=bool(ppo.norm_reward), gamma=ppo.gamma)
    agent = PPO(
        "MlpPolicy",
        venv,
        n_steps=ppo.n_steps,
        batch_size=ppo.batch_size,
        n_epochs=ppo.n_epochs,
        learning_rate=ppo.learning_rate,
        gamma=ppo.gamma,
        gae_lambda=ppo.gae_lambda,
        clip_range=ppo.clip_range,
        ent_coef=ppo.ent_coef,
        target_kl=ppo.target_kl,
        policy_kwargs=dict(
            net_arch=dict(pi=list(ppo.net_arch), vf=list(ppo.net_arch)),
            activation_fn=torch.nn.Tanh,
            log_std_init=ppo.log_std_init,
        ),
        seed=config.seed,
        device="cpu",
        verbose=0,
    )
    return agent, venv


def _session_logger(out: Path, start_steps: int) -> Any:
    """The SB3 logger of this session: CSV, and TensorBoard where it is installed, in a new ``tb/run_*``."""
    from stable_baselines3.common.logger import configure

    fmt = ["csv"]
    try:
        import tensorboard  # noqa: F401

        fmt.append("tensorboard")
    except ImportError:
        pass
    return configure(str(_new_log_dir(out, start_steps)), fmt)


def _run_record(
    config: TrainConfig,
    run: _Run,
    steps_done: int,
    wall_s: float,
    sessions: list[dict[str, Any]],
    interrupted: dict[str, Any] | None = None,
) -> dict[str, Any]:
    """The run's config.json after ``steps_done`` PPO steps in ``wall_s`` [s] of ``sessions``."""
    env_cfg, models, ws = run.env_cfg, run.models, run.warm_start
    return {
        "schema": RUN_SCHEMA,
        "task": config.task,
        "env_id": ENV_IDS[config.task],
        "obs_dim": obs_dim(config.task, env_cfg.arm_obs),
        "action_dim": 3,
        "env": env_cfg.to_json(),
        "train_model_kind": (
            "free ball (evaluation model)" if env_cfg.model_path == models["eval_model"]["path"] else "virtual joint"
        ),
        "torque_limit": run.tau_max,
        "ppo": run.setup,
        "seed": config.seed,
        "steps_done": steps_done,
        "wall_s": wall_s,
        "sessions": sessions,
        "warm_start": ws,
        "env_steps_total": steps_done + (ws["env_steps"] if ws else 0),
        "friction_randomization": env_cfg.friction.source if env_cfg.friction else "off",
        "provenance": models,
        "tool": tool_version(),
        "library_versions": _versions(),
        "interrupted": interrupted,
    }


def _learn(config: TrainConfig, run: _Run, agent: Any, venv: Any) -> dict[str, Any]:
    """PPO up to ``config.steps``; a stop signal ends it at the next step, a crash keeps a checkpoint."""
    import torch

    freeze = 0
    if run.warm_start and int(agent.num_timesteps) == 0:
        freeze = int(run.warm_start.get("critic_warmup_rollouts", 0))
    start_steps = int(agent.num_timesteps)
    remaining = config.steps - start_steps
    mem = PeakMemory()
    mem.start()
    t0 = time.perf_counter()
    with StopSignals() as stop:
        try:
            if remaining > 0:
                agent.learn(
                    total_timesteps=remaining,
                    callback=_callbacks(config, freeze, stop),
                    reset_num_timesteps=not config.resume,
                    progress_bar=False,
                )
        except Exception:
            if stop.signum is None:  # a crash: keep what was learnt as a checkpoint (--resume continues from it)
                mem.stop()
                try:
                    if all(bool(torch.isfinite(q).all()) for q in agent.policy.parameters()):
                        save_checkpoint(agent, venv, config.out)
                except Exception:  # the error that stopped training is the one to report
                    pass
                raise
            # a worker ended after the stop signal; the policy and statistics live here, so save them
        wall = time.perf_counter() - t0
        return _save_session(config, run, agent, venv, stop, start_steps, wall, mem.stop())


def _save_session(
    config: TrainConfig,
    run: _Run,
    agent: Any,
    venv: Any,
    stop: StopSignals,
    start_steps: int,
    wall: float,
    peak: float,
) -> dict[str, Any]:
    """Save the policy, the config with this session's record (``wall`` [s], ``peak`` RSS [GiB]) and the curve."""
    out = config.out
    save_state(agent, venv, out / POLICY_FILE, out / NORM_FILE)
    done = int(agent.num_timesteps)
    interrupted = (
        {"signal": stop.name, "exit_code": 128 + stop.signum, "steps_done": done, "time": now_utc()}
        if stop.signum is not None
        else None
    )
    session = {
        "time": now_utc(),
        "steps": done - start_steps,
        "wall_s": wall,
        "peak_rss_gib": peak,
        "time_limit_s": config.session.time_limit,
        "n_envs": run.n_envs,
        "cpus": os.cpu_count(),
        "env_overrides": {
            k: (v if not hasattr(v, "__dataclass_fields__") else str(v)) for k, v in config.env.overrides.items()
        },
        "resumed_from": run.resumed_from or (POLICY_FILE if config.resume else None),
        "interrupted": stop.name,
    }
    prev = run.prev
    wall_s = (prev["wall_s"] if prev else 0.0) + wall
    record = _run_record(config, run, done, wall_s, (prev.get("sessions", []) if prev else []) + [session], interrupted)
    _write_json(out / CONFIG_FILE, record)
    try:
        venv.close()
    except (OSError, EOFError):  # a worker that already ended
        pass
    plot_learning_curve(collect_progress(out), out / LEARNING_CURVE_FILE, f"PPO {config.task}")
    return record


def summary(config: dict[str, Any], out: str | Path) -> str:
    """What ``ballbot train`` prints after a session: steps, speed, memory, randomization, files, models."""
    s = config["sessions"][-1]
    lines = [
        f"trained {config['task']}: {config['steps_done']} steps in total, this session {s['steps']} steps in "
        f"{s['wall_s']:.0f} s ({s['steps'] / max(s['wall_s'], 1e-9):.0f} steps/s, {s['n_envs']} envs), "
        f"peak RSS {s['peak_rss_gib']:.2f} GiB",
        f"friction randomization: {config['friction_randomization']}",
    ]
    if config.get("warm_start"):
        w = config["warm_start"]
        lines.append(
            f"warm start: DAgger from the static LQR, {w['env_steps']} env steps in {w['wall_s']:.0f} s; "
            f"{config['env_steps_total']} env steps in total"
        )
    lines.append(f"wrote {out}/policy.zip, vecnormalize.pkl, config.json, learning_curve.png")
    lines.append(json.dumps({k: config["provenance"][k] for k in ("train_model", "eval_model", "fit_report")}))
    return "\n".join(lines)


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


def _warm_start(agent: Any, venv: Any, config: TrainConfig, run: _Run) -> dict[str, Any]:
    """Imitate the static LQR of the run's evaluation model (``config.warm_start``, DAgger) and load the
    result into ``agent`` and ``venv``; returns the warm start's record."""
    import mujoco

    from rl.benchmark.evaluate import teacher_factory
    from rl.control.lqr import teacher_q
    from rl.training.imitation import dagger, load_into_ppo

    opts, env_cfg = config.warm_start, run.env_cfg
    if opts.teacher != "lqr-static":
        raise TrainError(f"unknown warm-start teacher {opts.teacher!r} (lqr-static)")
    randomized = config.env.randomize_from is not None and env_cfg.friction is not None
    eval_model = run.models["eval_model"]["path"]
    m = mujoco.MjModel.from_xml_path(str(eval_model))
    teacher = teacher_factory(m, config.task, model_path=eval_model)
    progress = config.session.progress
    ws = dagger(
        config.task,
        eval_model,
        teacher,
        run.tau_max,
        opts.dagger,
        progress=progress,
        log=(lambda line: print(line, flush=True)) if progress else None,
        arm_obs=env_cfg.arm_obs,
        gyro_noise=env_cfg.gyro_noise,
        randomization=env_cfg.friction if randomized else None,
    )
    load_into_ppo(agent, ws, venv)
    return {
        **opts.to_json(),
        "randomized": randomized,
        **ws.record(),
        "seed": opts.dagger.seed,
        "model": str(eval_model),
        "teacher_q": teacher_q(config.task),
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
