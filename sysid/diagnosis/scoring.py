"""Time split of the recordings and the scoring of one candidate model (training fit, held-out likelihood)."""

from __future__ import annotations

import math
import time
from collections.abc import Mapping, Sequence
from dataclasses import dataclass

import numpy as np

from sysid.diagnosis.thresholds import CANDIDATE_TOL
from sysid.errors import FitError
from sysid.fit.metrics import nrmse
from sysid.fit.problem import OutputErrorProblem, Segment
from sysid.recording.base import Recording
from tribology import (
    ComposedModel,
    CoulombViscous,
    Effect,
    RotorModel,
)


@dataclass
class Split:
    train: list[Segment]
    test: list[Segment]
    full: list[Segment]


def time_split(recordings: Sequence[Recording], holdout: float) -> Split:
    train, test = [], []
    for r in recordings:
        s = int(round(r.n * (1.0 - holdout)))
        if s < 100 or r.n - s < 100:
            raise FitError(f"{r.label}: too short to hold out {holdout:.0%} ({r.n} samples); record longer")
        train.append((r, 0, s))
        test.append((r, s, r.n))
    return Split(train, test, [(r, 0, r.n) for r in recordings])


@dataclass
class Candidate:
    """One fitted model (nominal or with effects) and its scores."""

    effects: tuple[Effect, ...]
    values: dict[str, float]
    rss_train: float
    n_train: int
    k: int
    rss_test: float
    n_test: int
    nrmse_test: float
    fit_time_s: float
    iterations: int = 0

    @property
    def name(self) -> str:
        return "+".join(e.name for e in self.effects) or "coulomb_viscous"

    @property
    def bic(self) -> float:
        return self.n_train * math.log(self.rss_train / self.n_train) + self.k * math.log(self.n_train)


def candidate_model(effects: Sequence[Effect]) -> RotorModel:
    return ComposedModel(effects) if effects else CoulombViscous()


def _free_names(model: RotorModel, effects: Sequence[Effect]) -> list[str]:
    fixed = {n for e in effects for n in e.integer}
    return [n for n in model.parameter_names() if n not in fixed]


def _rss(problem: OutputErrorProblem, values: Mapping[str, float]) -> float:
    v = problem.simulate(values)
    w = problem.data["w"] > 0
    return float(np.sum((v - problem.data["y"])[w] ** 2))


def _n(problem: OutputErrorProblem) -> int:
    return int(np.count_nonzero(problem.data["w"] > 0))


def score_candidate(
    effects: Sequence[Effect],
    starts: Sequence[Mapping[str, float]],
    split: Split,
    n_fit: int = 2,
    max_iter: int = 100,
    tol: float = 1e-9,
) -> Candidate:
    """Screen the starts by simulation, fit the ``n_fit`` best on the training part, score the winner held out."""
    t0 = time.perf_counter()
    model = candidate_model(effects)
    names = model.parameter_names()
    starts = [clip_to_bounds(model, {k: float(s[k]) for k in names}) for s in starts]
    free = _free_names(model, effects)
    integer = [n for e in effects for n in e.integer]
    problems: dict[tuple, OutputErrorProblem] = {}

    def problem(s):
        key = tuple(s[n] for n in integer)  # one problem per integer setting (e.g. cogging harmonic)
        if key not in problems:
            problems[key] = OutputErrorProblem(model, split.train, free, dict(zip(integer, key)))
        return problems[key]

    ranked = sorted(starts, key=lambda s: _rss(problem(s), s)) if len(starts) > 1 else starts
    best: tuple[float, dict, OutputErrorProblem] | None = None
    iters = 0
    for s in ranked[:n_fit]:
        prob = problem(s)
        values, info = prob.solve(s, max_iter=max_iter, tol=tol)
        iters += info["iterations"]
        rss = _rss(prob, values)
        if best is None or rss < best[0]:
            best = (rss, values, prob)
    rss_train, values, prob = best
    test = OutputErrorProblem(model, split.test, free, {n: values[n] for n in integer})
    v = test.simulate(values)
    w = test.data["w"] > 0
    rss_test = float(np.sum((v - test.data["y"])[w] ** 2))
    return Candidate(
        tuple(effects),
        values,
        rss_train,
        _n(prob),
        len(free),
        rss_test,
        int(np.count_nonzero(w)),
        nrmse(test.data["y"][w], v[w]),
        time.perf_counter() - t0,
        iters,
    )


def _job(args) -> Candidate:
    effect, starts, n_fit, max_iter, _snr, split = args
    return score_candidate([effect], starts, split, n_fit=n_fit, max_iter=max_iter, tol=CANDIDATE_TOL)


def run_candidates(jobs: list, split: Split, workers: int) -> list[Candidate]:
    """Fit the candidates, on ``workers`` processes (fork) when there is more than one."""
    args = [(*job, split) for job in jobs]
    if workers <= 1 or len(jobs) < 2:
        return [_job(a) for a in args]
    import multiprocessing as mp
    from concurrent.futures import ProcessPoolExecutor

    # the heaviest first, so the two workers finish together
    order = sorted(range(len(args)), key=lambda i: -len(args[i][0].parameters) * args[i][2])
    with ProcessPoolExecutor(max_workers=workers, mp_context=mp.get_context("fork")) as pool:
        done = dict(zip(order, pool.map(_job, [args[i] for i in order])))
    return [done[i] for i in range(len(args))]


def clip_to_bounds(model: RotorModel, values: Mapping[str, float]) -> dict[str, float]:
    return {
        n: float(np.clip(values[n], model.parameter(n).lower, model.parameter(n).upper))
        for n in model.parameter_names()
    }
