"""Warm start for PPO: DAgger from a teacher controller (the benchmark's LQR) into the actor.

The paper starts PPO from a random policy. Here that start spends the 2-core budget on
learning to stand: from scratch the policy balances after ~40k steps but its tracking terms
stay near zero for 1e6+ steps (docs/rl.md). ``ballbot train --warm-start lqr`` instead
first imitates the LQR designed on the identified model (DAgger, Ross et al. 2011: the
teacher labels every state, the student drives from the second iteration on), then hands the
64-64 tanh actor and the observation statistics to PPO, which fine-tunes them with the
paper's reward. The DAgger rollouts run through the benchmark protocol (``rl.benchmark.trials``)
on the evaluation model, with trial seeds disjoint from the evaluation's; their environment
steps are counted in the run's step total.
"""

from __future__ import annotations

import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

import mujoco
import numpy as np
from stable_baselines3.common.running_mean_std import RunningMeanStd

from model_gen.names import N_WHEELS
from rl.benchmark.trials import make_trials
from rl.policy.loading import LoadedPolicy, ObservationMap
from rl.randomization import DomainRandomization, sample_randomization
from rl.tasks import Calibration, Controller, Observation, TrialSpec
from rl.training.config import DAggerConfig


class DAggerController:
    """Records (student observation, teacher action) pairs; the teacher or the student drives."""

    name = "dagger"

    def __init__(self, teacher: Controller, obs_map: ObservationMap, student: LoadedPolicy | None, beta: float) -> None:
        self.teacher, self.obs_map, self.student, self.beta = teacher, obs_map, student, float(beta)
        self._x: list[np.ndarray] = []
        self._y: list[np.ndarray] = []
        self.teacher_drives = True

    def reset(self, spec: TrialSpec, calib: Calibration) -> None:
        self.teacher.reset(spec, calib)
        self.obs_map.reset(spec, calib)
        self.teacher_drives = self.student is None or np.random.default_rng(spec.seed + 1).random() < self.beta
        self._x, self._y = [], []

    def act(self, obs: Observation) -> np.ndarray:
        x = self.obs_map(obs)
        u = np.asarray(self.teacher.act(obs), float).reshape(N_WHEELS)
        self._x.append(x)
        self._y.append(np.clip(u / self.obs_map.tau, -1.0, 1.0))
        if self.teacher_drives:
            return u
        return self.student.action(x) * self.obs_map.tau

    def trial_extra(self) -> dict[str, Any]:
        return {
            "obs": np.asarray(self._x, np.float32),
            "action": np.asarray(self._y, np.float32),
            "teacher_drives": self.teacher_drives,
        }


@dataclass(frozen=True)
class DAggerFactory:
    """Picklable: builds a DAggerController in a benchmark worker (numpy only, no torch)."""

    teacher: Callable[[mujoco.MjModel], Controller]
    task: str
    tau: float
    student: LoadedPolicy | None
    beta: float
    arm_obs: bool = False

    def __call__(self, m: mujoco.MjModel) -> DAggerController:
        return DAggerController(
            self.teacher(m), ObservationMap(self.task, self.tau, self.arm_obs), self.student, self.beta
        )


@dataclass
class WarmStart:
    """The imitation result: actor layers (W, b), observation statistics and the record."""

    layers: list[tuple[np.ndarray, np.ndarray]]
    obs_mean: np.ndarray
    obs_var: np.ndarray
    env_steps: int
    samples: int
    history: list[dict[str, Any]] = field(default_factory=list)
    wall_s: float = 0.0

    def as_policy(self, task: str, tau: float, clip_obs: float = 10.0, epsilon: float = 1e-8) -> LoadedPolicy:
        return LoadedPolicy(
            config={"task": task, "torque_limit": tau, "env": {}},
            layers=self.layers,
            obs_mean=self.obs_mean,
            obs_var=self.obs_var,
            clip_obs=clip_obs,
            epsilon=epsilon,
        )

    def record(self) -> dict[str, Any]:
        return {"env_steps": self.env_steps, "samples": self.samples, "wall_s": self.wall_s, "history": self.history}


def fit_actor(
    X: np.ndarray,
    Y: np.ndarray,
    hidden: Sequence[int] = (64, 64),
    epochs: int = 40,
    batch: int = 512,
    lr: float = 1e-3,
    seed: int = 0,
    clip_obs: float = 10.0,
    epsilon: float = 1e-8,
) -> tuple[list[tuple[np.ndarray, np.ndarray]], np.ndarray, np.ndarray, float]:
    """Least-squares fit of a tanh MLP (SB3's actor shape) to normalized actions.

    X: (n, obs) raw observations, Y: (n, 3) actions in [-1, 1]. Inputs are normalized the
    way VecNormalize does (mean, var of X; clip). Returns (layers, mean, var, final mse).
    """
    import torch

    torch.manual_seed(seed)
    mean, var = X.mean(0).astype(float), X.var(0).astype(float)
    Xn = np.clip((X - mean) / np.sqrt(var + epsilon), -clip_obs, clip_obs)
    xt, yt = torch.as_tensor(Xn, dtype=torch.float32), torch.as_tensor(Y, dtype=torch.float32)
    mods: list[torch.nn.Module] = []
    n_in = X.shape[1]
    for h in hidden:
        mods += [torch.nn.Linear(n_in, h), torch.nn.Tanh()]
        n_in = h
    mods.append(torch.nn.Linear(n_in, Y.shape[1]))
    net = torch.nn.Sequential(*mods)
    opt = torch.optim.Adam(net.parameters(), lr=lr)
    sched = torch.optim.lr_scheduler.CosineAnnealingLR(opt, T_max=epochs)
    g = torch.Generator().manual_seed(seed)
    n = len(xt)
    for _ in range(epochs):
        perm = torch.randperm(n, generator=g)
        for k in range(0, n, batch):
            i = perm[k : k + batch]
            loss = torch.mean((net(xt[i]) - yt[i]) ** 2)
            opt.zero_grad()
            loss.backward()
            opt.step()
        sched.step()
    with torch.no_grad():
        mse = float(torch.mean((net(xt) - yt) ** 2))
    layers = [
        (m.weight.detach().numpy().astype(float), m.bias.detach().numpy().astype(float))
        for m in net
        if isinstance(m, torch.nn.Linear)
    ]
    return layers, mean, var, mse


def dagger_trials(
    task: str,
    m: mujoco.MjModel,
    seed: int,
    levels: Sequence[int],
    trials_per_level: int,
    horizon: int | None,
    transient_trials_per_level: int,
    transient_horizon: int,
    gyro_noise: float | None = None,
    randomization: DomainRandomization | None = None,
) -> list[TrialSpec]:
    """The trials of one DAgger iteration (``seed``): per level the full ones (``horizon`` control steps, or
    the protocol's) and the transient ones (``transient_horizon``); with ``randomization`` each trial's
    friction values, drawn from its own seed."""
    specs: list[TrialSpec] = []
    for lv in levels:
        lv_specs = make_trials(task, lv, trials_per_level + transient_trials_per_level, seed, m)
        if horizon:
            lv_specs[:trials_per_level] = [replace(s, horizon=int(horizon)) for s in lv_specs[:trials_per_level]]
        lv_specs[trials_per_level:] = [replace(s, horizon=int(transient_horizon)) for s in lv_specs[trials_per_level:]]
        specs += lv_specs
    if gyro_noise is not None:
        specs = [replace(s, gyro_noise=float(gyro_noise)) for s in specs]
    if randomization is not None:
        draw = lambda s: sample_randomization(np.random.default_rng([s.seed, 7]), randomization)  # noqa: E731
        specs = [replace(s, randomization=draw(s)) for s in specs]
    return specs


def dagger(
    task: str,
    model_path: str | Path,
    teacher: Callable[[mujoco.MjModel], Controller],
    tau: float,
    config: DAggerConfig,
    *,
    workers: int | None = None,
    progress: bool = False,
    log: Callable[[str], None] | None = None,
    arm_obs: bool = False,
    gyro_noise: float | None = None,
    randomization: DomainRandomization | None = None,
) -> WarmStart:
    """DAgger: iteration 0 the teacher drives, later iterations the current student drives
    (each trial driven by the teacher with probability beta_i); every state is labelled by
    the teacher and the student is refitted on all data so far.

    Trials follow the benchmark's levels and protocol on ``model_path`` (free ball), with
    seeds ``config.seed + iteration``; ``config.horizon`` shortens them (control steps). ``tau``
    [N m] is the torque of action 1. ``arm_obs`` and ``gyro_noise`` [rad/s] follow the training
    env's config (ablations); ``workers`` processes run the trials (None: the benchmark's default).

    ``config.transient_trials_per_level`` more trials per level and iteration run only the first
    ``config.transient_horizon`` control steps: the recovery from the random initial state, where
    the teacher saturates, is one short stretch of a full trial and otherwise rare in the data.

    ``randomization``: every trial runs on the model with friction values drawn from these ranges
    (``TrialSpec.randomization``, one draw per trial from its seed); the teacher stays the one designed
    on ``model_path``, so the student learns the teacher's actions over the states the randomized
    physics visits (friction and delay only: the masses, and so x_COM, are ``model_path``'s).
    """
    from rl.benchmark.evaluate import run_trials

    c = config
    if c.transient_trials_per_level < 0 or c.transient_horizon < 1:
        raise ValueError(
            f"transient trials need a count >= 0 and a horizon >= 1 step "
            f"(got {c.transient_trials_per_level}, {c.transient_horizon})"
        )
    t0 = time.perf_counter()
    m = mujoco.MjModel.from_xml_path(str(model_path))
    betas = list(c.betas) if c.betas is not None else [1.0] + [0.0] * (c.iterations - 1)
    X: list[np.ndarray] = []
    Y: list[np.ndarray] = []
    student: LoadedPolicy | None = None
    history: list[dict[str, Any]] = []
    steps = 0
    ws: WarmStart | None = None
    for it in range(c.iterations):
        specs = dagger_trials(
            task, m, c.seed + it, c.levels, c.trials_per_level, c.horizon, c.transient_trials_per_level,
            c.transient_horizon, gyro_noise, randomization,
        )  # fmt: skip
        beta = betas[min(it, len(betas) - 1)]
        factory = DAggerFactory(teacher, task, tau, student, beta, arm_obs)
        res = run_trials(model_path, specs, factory, workers, progress, desc=f"dagger {task} it{it}")
        xs = np.concatenate([r.extra["obs"] for r in res if len(r.extra["obs"])])
        ys = np.concatenate([r.extra["action"] for r in res if len(r.extra["action"])])
        steps += int(sum(r.steps for r in res))
        pre_mse = float(np.mean((np.array([student.action(x) for x in xs]) - ys) ** 2)) if student else None
        X.append(xs)
        Y.append(ys)
        layers, mean, var, mse = fit_actor(np.concatenate(X), np.concatenate(Y), epochs=c.epochs, seed=it)
        ws = WarmStart(layers, mean, var, steps, int(sum(len(x) for x in X)))
        student = ws.as_policy(task, tau)
        row = _iteration_row(it, beta, res, len(xs), steps, c.trials_per_level, pre_mse, mse)
        history.append(row)
        if log:
            log(
                f"dagger it{it}: beta {beta}, {len(xs)} samples, teacher success {row['teacher_success']}, "
                f"student success {row['student_success']}, label mse before refit {pre_mse}, fit mse {mse:.2e}"
            )
    assert ws is not None
    ws.history = history
    ws.wall_s = time.perf_counter() - t0
    return ws


def _iteration_row(
    it: int,
    beta: float,
    res: Sequence[Any],
    n_new: int,
    steps: int,
    trials_per_level: int,
    pre_mse: float | None,
    mse: float,
) -> dict[str, Any]:
    """One DAgger iteration's history row: its trials' successes (who drove), samples and fit errors."""
    drove = [r for r in res if not r.extra["teacher_drives"]]
    full = [r for r in drove if r.spec.trial < trials_per_level]
    return {
        "iteration": it,
        "beta": beta,
        "trials": len(res),
        "new_samples": n_new,
        "env_steps": steps,
        "teacher_success": float(np.mean([r.success for r in res if r.extra["teacher_drives"]]))
        if len(drove) < len(res)
        else None,
        "student_success": float(np.mean([r.success for r in drove])) if drove else None,
        "transient_trials": int(sum(r.spec.trial >= trials_per_level for r in res)),
        "student_success_full_trials": float(np.mean([r.success for r in full])) if full else None,
        "label_mse_before_refit": pre_mse,
        "fit_mse": mse,
    }


class FrozenRunningMeanStd(RunningMeanStd):
    """Observation statistics that PPO's rollouts do not update (the actor was fitted on them).

    VecNormalize updates its running statistics on every step; for an imitation-initialized
    actor that silently changes the policy (in a first run the tracking reward fell by 45 %
    over three rollouts with the actor's weights frozen). Same attributes as SB3's
    RunningMeanStd; ``update`` does nothing.
    """

    def __init__(self, mean: np.ndarray, var: np.ndarray, count: float) -> None:
        super().__init__(shape=np.shape(mean))
        self.mean, self.var, self.count = np.asarray(mean, float).copy(), np.asarray(var, float).copy(), float(count)

    def update(self, arr: np.ndarray) -> None:  # noqa: ARG002 - fixed on purpose
        return None

    def copy(self) -> FrozenRunningMeanStd:
        return FrozenRunningMeanStd(self.mean, self.var, self.count)


def load_into_ppo(agent: Any, ws: WarmStart, venv: Any, log_std: float | None = None) -> None:
    """Copy the imitation actor into an SB3 PPO agent and fix its VecNormalize observation
    statistics to the imitation data's (see :class:`FrozenRunningMeanStd`)."""
    import torch

    lin = [
        m
        for m in list(agent.policy.mlp_extractor.policy_net) + [agent.policy.action_net]
        if isinstance(m, torch.nn.Linear)
    ]
    if len(lin) != len(ws.layers):
        raise ValueError(f"actor has {len(lin)} linear layers, the imitation fit {len(ws.layers)}")
    with torch.no_grad():
        for mod, (W, b) in zip(lin, ws.layers):
            if tuple(mod.weight.shape) != W.shape:
                raise ValueError(f"actor layer {tuple(mod.weight.shape)} vs imitation {W.shape}")
            mod.weight.copy_(torch.as_tensor(W, dtype=mod.weight.dtype))
            mod.bias.copy_(torch.as_tensor(b, dtype=mod.bias.dtype))
        if log_std is not None:
            agent.policy.log_std.fill_(float(log_std))
    venv.obs_rms = FrozenRunningMeanStd(ws.obs_mean, ws.obs_var, ws.samples)


def actor_parameters(agent: Any) -> list[Any]:
    """The parameters PPO's actor owns (frozen during the critic warm-up)."""
    p = agent.policy
    return [*p.mlp_extractor.policy_net.parameters(), *p.action_net.parameters(), p.log_std]
