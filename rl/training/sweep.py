"""Sweeps of PPO trainings and their benchmark evaluations on Ray (``ballbot sweep``).

A sweep spec (TOML or JSON) holds the base training options (those of ``ballbot train``), the axes
to sweep (``seed``, ``ablation`` and the friction ranges of the domain randomization) and the
evaluation of every run (the benchmark of ``ballbot eval``). The runs are the Cartesian product of
the axes. Everything is checked before anything runs: the spec, the per-policy step budget
(:data:`MAX_STEPS_PER_POLICY`) and the estimated wall time of the whole sweep against its budget.

Each run is one Ray task that trains into ``DIR/runs/<run name>`` (:func:`rl.training.ppo.train`)
and then evaluates the policy (:func:`rl.benchmark.evaluate.evaluate`); ``DIR/results.json`` and
``DIR/results.md`` are rewritten (by rename) after every run. A rerun on the same DIR skips the runs
that are done and reruns the failed ones; a DIR that holds another sweep is refused.

The option handling of ``ballbot train`` lives in :mod:`ballbot.train` (a layer above this one):
the command layer describes the options (:class:`Option`) and builds each run's
:class:`rl.training.config.TrainConfig`; this module validates, plans, estimates, runs and tabulates.
"""

from __future__ import annotations

import hashlib
import itertools
import json
import math
import os
import time
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from rl.benchmark.evaluate import format_cell
from rl.tasks import HORIZON, LEVEL_NAMES, LEVELS, VELOCITY_RESETS
from rl.training.config import PAPER_N_ENVS, SEED_MAX, PPOSettings, TrainConfig, WarmStartConfig
from sysid.output import write_atomic
from sysid.provenance import now_utc
from tribology.errors import BallbotError

MAX_STEPS_PER_POLICY = 4_000_000  # the per-policy budget: the paper's 4e6 PPO steps
SWEEP_SCHEMA = "ballbot-sysid/sweep/1"
RESULTS_JSON = "results.json"
RESULTS_MD = "results.md"
RUNS_DIR = "runs"

TOP_KEYS = ("budget_hours", "throughput", "train", "sweep", "eval")
FRICTION_AXES = ("floor_slide", "wheel_coulomb", "torsion")  # rl.randomization.DomainRandomization fields
AXES = ("seed", "ablation", *FRICTION_AXES)
EVAL_KEYS = ("levels", "trials", "velocity_reset", "seed")
# ballbot train options a sweep sets itself (out, resume, force, progress) or that would leave a run unfinished
NOT_IN_SPEC = {
    "out": "each run trains into DIR/runs/<run name>",
    "resume": "a rerun of the sweep skips finished runs and restarts failed ones",
    "force": "a rerun of the sweep skips finished runs and restarts failed ones",
    "no_progress": "runs show no progress bar",
    "time_limit": "the sweep has its own budget (budget_hours); a time-limited run would stay unfinished",
    "ablation": "ablation is a sweep axis: list it under [sweep]",
}

# Calibration: vectorised steps of the run's env config in this process, and the share of a PPO run's
# wall time that is environment stepping (the rest: SB3 updates, pipes). Measured on the 2-core machine
# of docs/rl.md ("Sweeps"): 338 PPO steps/s with 2 SubprocVecEnv envs against 1140 env steps/s here.
CALIBRATION_STEPS = 200
PPO_FRACTION = 0.3


class SweepError(BallbotError):
    """A sweep cannot be run as asked (bad spec, over budget, a DIR of another sweep)."""


@dataclass(frozen=True)
class Option:
    """One ``ballbot train`` option as a spec key: kind (int, float, str, bool, list), choices, default."""

    kind: str
    choices: tuple[Any, ...] | None = None
    default: Any = None


@dataclass(frozen=True)
class Spec:
    source: str
    train: dict[str, Any]  # base options (ballbot train's, underscores), paths absolute
    axes: dict[str, list[Any]]  # axis -> values, in the spec's order
    eval: dict[str, Any]  # levels, trials, velocity_reset, seed
    budget_hours: float | None = None
    throughput: float | None = None  # PPO steps/s per run, given instead of the calibration

    def fingerprint(self) -> dict[str, Any]:
        """What defines the runs (not the budget): compared with the spec of a DIR's earlier sweep."""
        return {"train": self.train, "axes": self.axes, "eval": self.eval}

    def sha256(self) -> str:
        return hashlib.sha256(json.dumps(self.fingerprint(), sort_keys=True).encode()).hexdigest()


@dataclass(frozen=True)
class Run:
    name: str
    values: dict[str, Any]  # axis -> value of this run
    options: dict[str, Any]  # ballbot train options of this run (base + seed + ablations)
    friction: dict[str, list[float]] = field(default_factory=dict)  # DomainRandomization fields replaced


# --------------------------------------------------------------------------- spec
def read_spec(path: str | Path) -> dict[str, Any]:
    """The raw spec of a TOML or JSON file (one-line SweepError when unreadable)."""
    p = Path(path)
    if not p.is_file():
        raise SweepError(f"{p}: no such sweep spec")
    text = p.read_text()
    if p.suffix.lower() == ".toml":
        try:
            import tomllib as toml
        except ImportError:  # pragma: no cover - Python 3.10
            try:
                import tomli as toml
            except ImportError:
                raise SweepError(f"{p}: reading TOML needs Python 3.11+ (tomllib) or `pip install tomli`") from None
        try:
            raw = toml.loads(text)
        except toml.TOMLDecodeError as exc:
            raise SweepError(f"{p}: not valid TOML ({exc})") from None
    elif p.suffix.lower() == ".json":
        try:
            raw = json.loads(text)
        except json.JSONDecodeError as exc:
            raise SweepError(f"{p}: not valid JSON ({exc})") from None
    else:
        raise SweepError(f"{p}: a sweep spec is a .toml or .json file")
    if not isinstance(raw, dict):
        raise SweepError(f"{p}: a sweep spec is a table (object) of budget_hours, train, sweep, eval")
    return raw


def _type_ok(value: Any, kind: str) -> bool:
    if kind == "bool":
        return isinstance(value, bool)
    if kind == "int":
        return isinstance(value, int) and not isinstance(value, bool)
    if kind == "float":
        return isinstance(value, (int, float)) and not isinstance(value, bool) and math.isfinite(value)
    if kind == "str":
        return isinstance(value, str)
    return False


def _number(value: Any) -> bool:
    return _type_ok(value, "float")


Fail = Callable[[str], SweepError]  # a spec error naming the spec file


def parse_spec(raw: Mapping[str, Any], source: str, options: Mapping[str, Option]) -> Spec:
    """Check every key, type and value of a spec; ``options``: ``ballbot train``'s (see :class:`Option`).

    Relative model and fit paths are taken from the spec file's folder.
    """
    src = Path(source).name

    def fail(msg: str) -> SweepError:
        return SweepError(f"{src}: {msg}")

    budget, tp = _parse_top(raw, fail)
    train = _parse_train(raw["train"], Path(source).resolve().parent, options, fail)
    axes = _parse_axes(raw["sweep"], train, options, fail)
    return Spec(
        source=str(source),
        train=train,
        axes=axes,
        eval=_parse_eval(raw["eval"], fail),
        budget_hours=float(budget) if budget is not None else None,
        throughput=float(tp) if tp is not None else None,
    )


def _parse_top(raw: Mapping[str, Any], fail: Fail) -> tuple[Any, Any]:
    """The top-level keys and tables; returns (budget_hours, throughput) as given (None when not)."""
    for k in raw:
        if k not in TOP_KEYS:
            raise fail(f"unknown key {k!r} (the spec takes {', '.join(TOP_KEYS)})")
    for k in ("train", "sweep", "eval"):
        if k not in raw:
            raise fail(f"missing table [{k}]")
        if not isinstance(raw[k], dict):
            raise fail(f"{k} must be a table (got {type(raw[k]).__name__})")
    budget = raw.get("budget_hours")
    if budget is not None and not (_number(budget) and budget > 0):
        raise fail(f"budget_hours must be a positive number (got {budget!r})")
    tp = raw.get("throughput")
    if tp is not None and not (_number(tp) and tp > 0):
        raise fail(f"throughput must be a positive number of steps/s (got {tp!r})")
    return budget, tp


def _parse_train(raw: Mapping[str, Any], base: Path, options: Mapping[str, Option], fail: Fail) -> dict[str, Any]:
    """[train]: the options of ballbot train, with _ for -; file paths made absolute from ``base``."""
    train: dict[str, Any] = {}
    for k, v in raw.items():
        if k in NOT_IN_SPEC:
            raise fail(f"train.{k} is not a sweep option ({NOT_IN_SPEC[k]})")
        opt = options.get(k)
        if opt is None or opt.kind == "list":
            raise fail(f"unknown key 'train.{k}' (the train table takes the options of ballbot train, _ for -)")
        if not _type_ok(v, opt.kind):
            raise fail(f"train.{k} must be {'a' if opt.kind != 'int' else 'an'} {opt.kind} (got {v!r})")
        if opt.choices is not None and v not in opt.choices:
            raise fail(f"train.{k} must be one of {', '.join(map(str, opt.choices))} (got {v!r})")
        train[k] = float(v) if opt.kind == "float" else v
    if "task" not in train:
        raise fail("train.task is missing (velocity or station)")
    if bool(train.get("model")) == bool(train.get("fit")):
        raise fail("train needs one of model (a model_gen robot MJCF) or fit (a fit report)")
    for k in ("model", "fit", "randomize_from"):
        if train.get(k):
            p = Path(train[k]).expanduser()
            p = p if p.is_absolute() else base / p
            if not p.is_file():
                raise fail(f"train.{k} {train[k]}: no such file ({p})")
            train[k] = str(p)
    steps = train.get("steps", (options.get("steps") or Option("int")).default)
    if steps is not None and steps > MAX_STEPS_PER_POLICY:
        raise fail(
            f"train.steps {steps} is over the per-policy budget of {_fmt_steps(MAX_STEPS_PER_POLICY)} steps "
            f"(MAX_STEPS_PER_POLICY)"
        )
    envs = train.get("envs") or (options.get("envs") or Option("int")).default or PAPER_N_ENVS
    n_steps = train.get("n_steps") or (options.get("n_steps") or Option("int")).default or PPOSettings().n_steps
    if isinstance(envs, int) and isinstance(n_steps, int) and 0 < envs and 0 < n_steps and n_steps * envs < 2:
        raise fail(f"train.n_steps x train.envs must be at least 2 (got {n_steps} x {envs})")
    return train


def _parse_axes(
    raw: Mapping[str, Any], train: Mapping[str, Any], options: Mapping[str, Option], fail: Fail
) -> dict[str, list[Any]]:
    """[sweep]: the axes and their values, in the spec's order."""
    axes: dict[str, list[Any]] = {}
    ablation_names = tuple((options.get("ablation") or Option("list")).choices or ())
    for k, vals in raw.items():
        if k not in AXES:
            raise fail(f"unknown axis 'sweep.{k}' (axes: {', '.join(AXES)})")
        if not isinstance(vals, list) or not vals:
            raise fail(f"sweep.{k} must be a non-empty list of values")
        out = [_axis_value(k, v, ablation_names, fail) for v in vals]
        dup = next((json.dumps(v) for i, v in enumerate(out) if v in out[:i]), None)
        if dup is not None:
            raise fail(f"sweep.{k} lists {dup} twice")
        if k == "ablation":
            _same_ablations(out, fail)
        axes[k] = out
    if "seed" in axes and "seed" in train:
        raise fail("seed is given in [train] and as the sweep axis sweep.seed; give one of them")
    no_fr = any("w/o-friction-randomization" in ([v] if isinstance(v, str) else v) for v in axes.get("ablation", []))
    if no_fr and any(k in axes for k in FRICTION_AXES):
        raise fail(
            "ablation w/o-friction-randomization switches the friction randomization off; "
            "drop it or the friction axes (" + ", ".join(k for k in FRICTION_AXES if k in axes) + ")"
        )
    return axes


def _same_ablations(values: Sequence[str | list[str]], fail: Fail) -> None:
    """Refuse two sweep.ablation values that switch on the same set of ablations (one training twice)."""
    seen: dict[frozenset[str], str | list[str]] = {}
    for v in values:
        key = frozenset(_ablations(v))
        if key in seen:
            raise fail(
                f"sweep.ablation lists {json.dumps(seen[key])} and {json.dumps(v)}: the same ablations "
                "(their order does not matter), so one training twice; give them once"
            )
        seen[key] = v


def _axis_value(axis: str, v: Any, ablation_names: Sequence[str], fail: Fail) -> Any:
    """One value of a sweep axis, checked: a seed, an ablation name (or list of names), a [low, high] range."""
    if axis == "seed":
        if not _type_ok(v, "int") or v < 0:
            raise fail(f"sweep.seed values must be integers of 0 or more (got {v!r})")
        if v > SEED_MAX:
            raise fail(f"sweep.seed values must be at most 2**32 - 1 = {SEED_MAX}, the trainer's range (got {v})")
        return v
    if axis == "ablation":
        names = [v] if isinstance(v, str) else v
        if not isinstance(names, list) or not names or not all(isinstance(n, str) for n in names):
            raise fail(f"sweep.ablation values are names or lists of names (got {v!r})")
        for n in names:
            if n != "none" and n not in ablation_names:
                raise fail(f"unknown ablation {n!r} in sweep.ablation (none, {', '.join(ablation_names)})")
        if "none" in names and len(names) > 1:
            raise fail(f"sweep.ablation: 'none' cannot be combined with other names (got {v!r})")
        if len(set(names)) != len(names):
            raise fail(f"sweep.ablation: {v!r} names an ablation twice")
        return v if isinstance(v, str) else list(v)
    if not (isinstance(v, list) and len(v) == 2 and all(_number(x) for x in v)):
        raise fail(f"sweep.{axis} values are [low, high] ranges (got {v!r})")
    lo, hi = float(v[0]), float(v[1])
    if not 0 <= lo <= hi:
        raise fail(f"sweep.{axis} range {v!r} must have 0 <= low <= high")
    return [lo, hi]


def _parse_eval(raw: Mapping[str, Any], fail: Fail) -> dict[str, Any]:
    """[eval]: the benchmark of every run (levels, trials, velocity reset, seed), defaults filled in."""
    ev = dict(raw)
    for k in ev:
        if k not in EVAL_KEYS:
            raise fail(f"unknown key 'eval.{k}' (eval takes {', '.join(EVAL_KEYS)})")
    if "levels" not in ev or "trials" not in ev:
        raise fail("eval needs levels (1-4, a number or a list) and trials")
    levels = ev["levels"] if isinstance(ev["levels"], list) else [ev["levels"]]
    if not levels:
        raise fail("eval.levels must name at least one level (1-4)")
    for lv in levels:
        if not _type_ok(lv, "int") or lv not in LEVELS:
            raise fail(f"eval.levels: level {lv!r} is out of range (1-4)")
    if len(set(levels)) != len(levels):
        raise fail(f"eval.levels lists a level twice ({levels})")
    if not _type_ok(ev["trials"], "int") or ev["trials"] < 1:
        raise fail(f"eval.trials must be an integer of at least 1 (got {ev['trials']!r})")
    reset = ev.get("velocity_reset", "rolling")
    if reset not in VELOCITY_RESETS:
        raise fail(f"eval.velocity_reset must be one of {', '.join(VELOCITY_RESETS)} (got {reset!r})")
    eseed = ev.get("seed", 0)
    if not _type_ok(eseed, "int") or eseed < 0:
        raise fail(f"eval.seed must be an integer of 0 or more (got {eseed!r})")
    return {"levels": levels, "trials": ev["trials"], "velocity_reset": reset, "seed": eseed}


# --------------------------------------------------------------------------- plan
def _fmt_range(v: Sequence[float]) -> str:
    return f"{v[0]:g}-{v[1]:g}"


def _ablations(v: str | list[str]) -> list[str]:
    names = [v] if isinstance(v, str) else list(v)
    return [] if names == ["none"] else names


def run_name(values: Mapping[str, Any]) -> str:
    """A run's folder name from its axis values, e.g. ``seed0_arm-obs_floor0.6-1.2_wheel0.08-0.12``."""
    parts = []
    for k, v in values.items():
        if k == "seed":
            parts.append(f"seed{v}")
        elif k == "ablation":
            parts.append("+".join(n.replace("/", "") for n in (_ablations(v) or ["none"])))
        else:
            parts.append({"floor_slide": "floor", "wheel_coulomb": "wheel", "torsion": "torsion"}[k] + _fmt_range(v))
    return "_".join(parts) or "run"


def plan(spec: Spec) -> list[Run]:
    """The runs: the Cartesian product of the axes, in the spec's order (the last axis changes fastest)."""
    keys = list(spec.axes)
    runs = []
    for combo in itertools.product(*(spec.axes[k] for k in keys)):
        values = dict(zip(keys, combo))
        options = dict(spec.train)
        if "seed" in values:
            options["seed"] = values["seed"]
        options["ablation"] = _ablations(values.get("ablation", "none"))
        friction = {k: list(values[k]) for k in FRICTION_AXES if k in values}
        runs.append(Run(run_name(values), values, options, friction))
    _unique_names(runs, Path(spec.source).name)
    return runs


def _unique_names(runs: Sequence[Run], src: str) -> None:
    """Refuse a plan in which two runs would share a name, so one folder (e.g. ranges equal to 6 digits)."""
    seen: dict[str, Run] = {}
    for r in runs:
        if r.name in seen:
            a, b = seen[r.name].values, r.values
            diff = ", ".join(f"{k} {json.dumps(a[k])} and {json.dumps(b[k])}" for k in a if a[k] != b[k])
            raise SweepError(
                f"{src}: two runs would both be named {r.name} ({diff}); make the values differ in their first 6 "
                "significant digits"
            )
        seen[r.name] = r


# --------------------------------------------------------------------------- budget
def _fmt_steps(n: float) -> str:
    if n >= 1e5:
        e = int(math.floor(math.log10(n)))
        return f"{n / 10**e:g}e{e}"
    return f"{int(n)}"


def fmt_time(s: float) -> str:
    if s >= 360:
        return f"{s / 3600:.1f} h"
    return f"{s / 60:.1f} min" if s >= 60 else f"{s:.0f} s"


def local_slots(cpus: int, envs: int) -> int:
    """Runs at once on ``cpus`` cores when a run takes min(envs, cpus) of them (at least 1)."""
    return max(1, cpus // max(1, min(envs, cpus)))


def calibrate(config: TrainConfig, steps: int = CALIBRATION_STEPS) -> float:
    """Environment steps/s of a run's env config: ``steps`` vectorised steps of its n_envs envs in this
    process (small N(0, 0.1) actions, resets included, as early in training), after one warm-up step.

    The model is the generated nominal robot of the run's kind (virtual joint unless ``models.free_ball``);
    the env overrides (ablations, settle steps, torque limit) and friction ranges are the run's.
    """
    from dataclasses import replace

    import numpy as np
    from stable_baselines3.common.vec_env import DummyVecEnv

    from rl.envs.config import EnvConfig
    from rl.envs.env import default_model_path
    from rl.randomization import DomainRandomization
    from rl.training.ppo import EnvFactory

    fr = config.env.friction_ranges or {}
    friction = replace(DomainRandomization(), **{k: tuple(v) for k, v in fr.items()})
    model = default_model_path(not config.models.free_ball)
    cfg = replace(EnvConfig(task=config.task, model_path=model, friction=friction), **config.env.overrides)
    n = int(config.session.n_envs or PAPER_N_ENVS)
    venv = DummyVecEnv([EnvFactory(cfg.to_json(), 1000 * k) for k in range(n)])
    rng = np.random.default_rng(0)
    venv.reset()
    venv.step(np.zeros((n, 3)))
    t0 = time.perf_counter()
    for _ in range(steps):
        venv.step(np.clip(rng.normal(0.0, 0.1, (n, 3)), -1, 1))
    dt = time.perf_counter() - t0
    venv.close()
    return steps * n / dt


def warm_start_steps(warm_start: WarmStartConfig | None) -> int:
    """Environment steps of a run's DAgger warm start (0 without one)."""
    if not warm_start:
        return 0
    w = warm_start.dagger
    per_level = w.trials_per_level * w.horizon + w.transient_trials_per_level * w.transient_horizon
    return int(w.iterations * len(w.levels) * per_level)


@dataclass(frozen=True)
class Estimate:
    runs: int
    steps: int  # PPO steps per run
    throughput: float  # PPO steps/s of one run (the slowest run's config when they differ)
    env_rate: float  # env steps/s of evaluation and warm start trials in one process
    slots: int
    train_s: float
    warm_start_s: float
    eval_s: float
    wall_s: float
    source: str  # "measured ..." or "from the spec"

    def explain(self) -> str:
        extra = "".join(
            f", + {fmt_time(s)} {what}"
            for s, what in ((self.warm_start_s, "warm start"), (self.eval_s, "evaluation"))
            if s > 0
        )
        return (
            f"{self.runs} run{'s' if self.runs != 1 else ''} x {_fmt_steps(self.steps)} steps at "
            f"{self.throughput:.0f} steps/s, {self.slots} slot{'s' if self.slots != 1 else ''}{extra}"
        )

    def to_json(self) -> dict[str, Any]:
        return {k: getattr(self, k) for k in self.__dataclass_fields__} | {"hours": self.wall_s / 3600}


def estimate(
    configs: Sequence[TrainConfig],
    evaluation: Mapping[str, Any],
    slots: int,
    cpus_per_run: int,
    throughput: float | None = None,
    measure: Callable[[TrainConfig], float] = calibrate,
) -> Estimate:
    """Wall time of the runs (one training config each) on ``slots`` parallel slots.

    A run's PPO throughput is ``throughput`` (steps/s, from the spec) or :data:`PPO_FRACTION` of the
    env steps/s that ``measure`` finds for its env config (measured once per distinct config); its
    trials (evaluation, warm start) step at the env rate on min(trials, ``cpus_per_run``) processes.
    The sweep takes the summed run time over the slots, and at least its longest run.
    """
    if not configs:
        return Estimate(0, 0, throughput or 0.0, 0.0, slots, 0.0, 0.0, 0.0, 0.0, "nothing to run")
    rates: dict[str, float] = {}
    per_run, train_s, ws_s, ev_s, tps = [], 0.0, 0.0, 0.0, []
    for cfg in configs:
        if throughput:
            tp, env_rate = throughput, throughput / PPO_FRACTION
        else:
            key = json.dumps(  # friction ranges and noise levels do not change the speed: not measured again
                {"task": cfg.task, "n_envs": cfg.session.n_envs, "free_ball": cfg.models.free_ball}
                | {"overrides": {k: repr(v) for k, v in cfg.env.overrides.items() if k != "gyro_noise"}},
                sort_keys=True,
            )
            if key not in rates:
                rates[key] = measure(cfg)
            env_rate = rates[key]
            tp = PPO_FRACTION * env_rate
        t = cfg.steps / tp
        w = warm_start_steps(cfg.warm_start) / env_rate
        trials = evaluation["trials"]
        e = len(evaluation["levels"]) * trials * HORIZON[cfg.task] / env_rate / max(1, min(trials, cpus_per_run))
        per_run.append(t + w + e)
        train_s, ws_s, ev_s = train_s + t, ws_s + w, ev_s + e
        tps.append(tp)
    wall = max(sum(per_run) / slots, max(per_run))
    if throughput:
        src = f"from the spec ({throughput:g} steps/s)"
    else:
        src = f"measured: {min(rates.values()):.0f} env steps/s in this process x {PPO_FRACTION:g} (PPO updates)"
    return Estimate(
        runs=len(configs),
        steps=int(max(cfg.steps for cfg in configs)),
        throughput=min(tps),
        env_rate=min(tps) / PPO_FRACTION,
        slots=slots,
        train_s=train_s,
        warm_start_s=ws_s,
        eval_s=ev_s,
        wall_s=wall,
        source=src,
    )


def check_budget(est: Estimate, budget_hours: float, where: str) -> None:
    """Refuse a sweep whose estimated wall time is over ``budget_hours`` (``where``: the option that set it)."""
    if est.wall_s > budget_hours * 3600:
        raise SweepError(f"sweep needs ~{fmt_time(est.wall_s)} ({est.explain()}) but {where} is {budget_hours:g}")


# --------------------------------------------------------------------------- results
def read_results(out: Path) -> dict[str, Any] | None:
    """DIR/results.json of an earlier sweep, or None; SweepError when it is not a sweep's."""
    p = Path(out) / RESULTS_JSON
    if not p.exists():
        return None
    try:
        data = json.loads(p.read_text())
    except (OSError, ValueError):
        data = None
    if not isinstance(data, dict) or data.get("schema") != SWEEP_SCHEMA:
        raise SweepError(f"{p}: not the results of a ballbot sweep (schema {SWEEP_SCHEMA}); use another --out")
    return data


def check_out(out: Path, spec: Spec) -> dict[str, Any] | None:
    """Refuse a DIR that holds another sweep (or runs without results); returns the earlier results."""
    prev = read_results(out)
    if prev is not None:
        if prev.get("spec_sha256") != spec.sha256():
            raise SweepError(
                f"{out} holds another sweep (spec sha256 {str(prev.get('spec_sha256'))[:12]}, this spec "
                f"{spec.sha256()[:12]}); give a new --out or the same spec"
            )
        return prev
    runs = Path(out) / RUNS_DIR
    if runs.is_dir() and any(runs.iterdir()):
        raise SweepError(f"{out} holds {RUNS_DIR}/ but no {RESULTS_JSON}, so not this sweep; give a new --out")
    return None


def finished_run(run_dir: Path, steps: int) -> dict[str, Any] | None:
    """The config of a finished training in ``run_dir`` (all ``steps``, not interrupted), else None."""
    from rl.policy.artefacts import CONFIG_FILE, NORM_FILE, POLICY_FILE, RUN_SCHEMA

    try:
        cfg = json.loads((run_dir / CONFIG_FILE).read_text())
    except (OSError, ValueError):
        return None
    if not isinstance(cfg, dict) or cfg.get("schema") != RUN_SCHEMA or cfg.get("interrupted"):
        return None
    if int(cfg.get("steps_done") or 0) < steps or not (run_dir / POLICY_FILE).is_file():
        return None
    return cfg if (run_dir / NORM_FILE).is_file() else None


def pending_record(run: Run, run_dir: str) -> dict[str, Any]:
    return {
        "name": run.name,
        "status": "pending",
        "error": None,
        "values": run.values,
        "options": run.options,
        "run_dir": run_dir,
        "steps": None,
        "train_wall_s": None,
        "eval_wall_s": None,
        "wall_s": None,
        "train": None,
        "eval": None,
    }


def markdown_table(results: Mapping[str, Any]) -> str:
    """One row per run: its axis values, status, steps, times and each level's benchmark metrics."""
    spec = results["spec"]
    axes = list(spec["axes"])
    task = spec["train"]["task"]
    levels = spec["eval"]["levels"]
    head = ["run", *axes, "status", "steps", "train (min)"]
    for lv in levels:
        if task == "velocity":
            head += [f"L{lv} success (%)", f"L{lv} MAE vx vy wz", f"L{lv} STD vx vy wz"]
        else:
            head += [f"L{lv} success (%)", f"L{lv} range (cm)", f"L{lv} speed (cm/s)"]
    head.append("error")
    rows = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    for r in results["runs"]:
        vals = []
        for k in axes:
            v = r["values"].get(k)
            vals.append(
                str(v)
                if k == "seed"
                else ("+".join(_ablations(v)) or "none")
                if k == "ablation"
                else f"[{v[0]:g}, {v[1]:g}]"
            )
        wall = r.get("train_wall_s")
        row = [r["name"], *vals, r["status"], str(r["steps"] if r["steps"] is not None else "/")]
        row.append(f"{wall / 60:.1f}" if wall is not None else "/")
        cells = (r.get("eval") or {}).get("cells", {})
        for lv in levels:
            c = cells.get(f"{task}/{lv}")
            if c is None:
                row += ["/", "/", "/"]
            elif task == "velocity":
                row += [format_cell(c["success_rate"], 0), format_cell(c.get("mae")), format_cell(c.get("std"))]
            else:
                row += [
                    format_cell(c["success_rate"], 0),
                    format_cell(c.get("range_cm")),
                    format_cell(c.get("speed_cm_s")),
                ]
        row.append((r.get("error") or "").replace("|", "/"))
        rows.append("| " + " | ".join(row) + " |")
    legend = ", ".join(f"L{lv}: {LEVEL_NAMES[lv]}" for lv in levels)
    return (
        "\n".join(rows)
        + f"\n\n{spec['eval']['trials']} trials per level, velocity reset {spec['eval']['velocity_reset']}; "
        + f"{legend}. MAE/STD in cm/s, cm/s, 1e-2 rad/s over the successful trials.\n"
    )


def write_results(out: Path, results: dict[str, Any]) -> None:
    """DIR/results.json and DIR/results.md, each written to a temp file and renamed."""
    out.mkdir(parents=True, exist_ok=True)
    results["updated"] = now_utc()
    write_atomic(out / RESULTS_JSON, json.dumps(results, indent=2) + "\n")
    write_atomic(out / RESULTS_MD, markdown_table(results))


# --------------------------------------------------------------------------- one run (a Ray task)
def evaluate_run(run_dir: Path, cfg: Mapping[str, Any], evaluation: Mapping[str, Any], workers: int) -> dict:
    """The benchmark of the policy in ``run_dir`` on its evaluation model (as ``ballbot eval``)."""
    import mujoco

    from rl.benchmark.evaluate import evaluate
    from rl.policy.loading import controller_factory

    task = cfg["task"]
    model_path = cfg["provenance"]["eval_model"]["path"]
    m = mujoco.MjModel.from_xml_path(str(model_path))
    table = evaluate(
        model_path,
        controller_factory(run_dir, task, m),
        [task],
        list(evaluation["levels"]),
        int(evaluation["trials"]),
        int(evaluation["seed"]),
        max(1, min(workers, int(evaluation["trials"]))),
        progress=False,
        controller_name=run_dir.name,
        velocity_reset=evaluation["velocity_reset"],
    )
    table.pop("_results", None)
    return {
        "task": task,
        "model": str(model_path),
        **{k: evaluation[k] for k in EVAL_KEYS},
        "wall_s": table["wall_s"],
        "cells": table["cells"],  # the benchmark's metrics per task/level, with its per-trial summaries
    }


def _one_line(exc: BaseException) -> str:
    text = str(exc).strip().splitlines()
    if isinstance(exc, BallbotError):
        return text[0] if text else type(exc).__name__
    return f"{type(exc).__name__}: {text[0]}" if text else type(exc).__name__


def run_one(job: Mapping[str, Any]) -> dict[str, Any]:
    """Train one run (unless its folder holds the finished training) and evaluate it; never raises.

    ``job``: ``record`` (its pending record), ``train`` (its :class:`TrainConfig`), ``eval`` (the spec's
    evaluation) and ``cpus``.
    """
    from dataclasses import replace

    from rl.training.ppo import run_steps, train

    rec = dict(job["record"])
    config: TrainConfig = job["train"]
    run_dir = config.out
    t0 = time.perf_counter()
    try:
        cfg = finished_run(run_dir, int(config.steps))
        if cfg is None:  # a new run, or what a failed or cancelled one left: replaced
            cfg = train(replace(config, force=run_steps(run_dir) is not None))
            if cfg.get("interrupted"):
                it = cfg["interrupted"]
                raise SweepError(f"training interrupted by {it['signal']} after {it['steps_done']} steps")
        rec.update(
            steps=int(cfg["steps_done"]),
            train_wall_s=float(cfg["wall_s"]),
            train={
                k: cfg.get(k)
                for k in ("task", "seed", "env", "ppo", "torque_limit", "friction_randomization", "warm_start")
            },
        )
        t1 = time.perf_counter()
        rec["eval"] = evaluate_run(run_dir, cfg, job["eval"], int(job.get("cpus") or 1))
        rec["eval_wall_s"] = time.perf_counter() - t1
        rec.update(status="done", error=None)
    except Exception as exc:  # one line in the results; the sweep goes on with the other runs
        rec.update(status="failed", error=_one_line(exc))
    rec["wall_s"] = time.perf_counter() - t0
    rec["finished"] = now_utc()
    return rec


# --------------------------------------------------------------------------- Ray
def _init_ray(address: str | None) -> Any:
    import logging

    try:
        import ray
    except ImportError:
        raise SweepError("ballbot sweep runs on Ray, which is not installed: pip install -e '.[rl]'") from None

    kw: dict[str, Any] = dict(include_dashboard=False, logging_level=logging.WARNING, configure_logging=True)
    try:
        if address:
            ray.init(address=address, **kw)
        else:
            ray.init(num_cpus=os.cpu_count() or 1, object_store_memory=128 * 1024**2, **kw)
    except Exception as exc:  # ConnectionError and Ray's own errors: one line
        raise SweepError(f"Ray: cannot start{' or reach ' + address if address else ''} ({_one_line(exc)})") from None
    return ray


def cluster_cpus(address: str) -> tuple[int, int]:
    """(CPUs in all, CPUs of the largest node) of the Ray cluster at ``address`` (connects and disconnects)."""
    ray = _init_ray(address)
    try:
        nodes = [n for n in ray.nodes() if n.get("Alive")]
        per_node = [int(n.get("Resources", {}).get("CPU", 0)) for n in nodes]
        return int(sum(per_node)), int(max(per_node, default=0))
    finally:
        ray.shutdown()


def execute(
    jobs: Sequence[Mapping[str, Any]],
    address: str | None,
    on_record: Callable[[dict[str, Any]], None],
) -> None:
    """One Ray task per job (``num_cpus`` = its ``cpus``); ``on_record`` gets each record as it finishes.

    Ctrl-C cancels the tasks still queued or running (their records say so, as failed, and a rerun
    restarts them) and raises KeyboardInterrupt once the finished ones are recorded.
    """
    ray = _init_ray(address)
    try:
        remote = ray.remote(run_one)
        refs = {
            remote.options(num_cpus=int(job["cpus"]), name=f"sweep:{job['record']['name']}").remote(job): job
            for job in jobs
        }
        try:
            while refs:
                done, _ = ray.wait(list(refs), num_returns=1)
                for ref in done:
                    job = refs.pop(ref)
                    try:
                        rec = ray.get(ref)
                    except Exception as exc:  # the worker died (killed, out of memory) or Ray failed
                        rec = {**job["record"], "status": "failed", "error": f"Ray: {_one_line(exc)}"}
                    on_record(rec)
        except KeyboardInterrupt:
            for ref in refs:
                ray.cancel(ref, force=True)
            for job in refs.values():
                on_record({**job["record"], "status": "failed", "error": "cancelled (Ctrl-C); a rerun restarts it"})
            raise
    finally:
        ray.shutdown()
