"""Time split of the recordings and the scoring of one candidate model (training fit, held-out likelihood)."""

from __future__ import annotations

import contextlib
import math
import time
from collections.abc import Mapping, Sequence
from dataclasses import dataclass

import numpy as np

from sysid.diagnosis.thresholds import (
    CANDIDATE_ITERATIONS,
    CANDIDATE_TOL,
    LATENCY_BRACKET,
    LATENCY_SCAN_MAX,
    MAX_SPLIT_BLOCKS,
    SPLIT_BLOCK_S,
)
from sysid.fit.metrics import nrmse
from sysid.fit.noise import NoiseModel
from sysid.fit.problem import OutputErrorProblem, Segment, noise_level
from sysid.recording.base import Recording
from tribology import (
    ComposedModel,
    CoulombViscous,
    Effect,
    Latency,
    RotorModel,
)
from tribology.errors import FitError


@dataclass
class Split:
    train: list[Segment]
    test: list[Segment]
    full: list[Segment]
    noise: NoiseModel | None = None  # velocity noise model (set once the nominal residual is known)


def time_split(recordings: Sequence[Recording], holdout: float) -> Split:
    """Hold out the last ``holdout`` of each of a few equal blocks of every recording.

    Every block's training part comes before its held-out part, so no held-out sample is predicted
    from data after it. The number of blocks (1 = the last part of the recording, up to
    ``MAX_SPLIT_BLOCKS`` of at least ``SPLIT_BLOCK_S``) is the one whose held-out samples look most
    like the training samples (share of moving samples, speed and command rate), so a recording that
    changes its excitation over time (slow ramps, then a chirp) is tested on both, and a periodic
    excitation is not held out only where the wheel rests.
    """
    train, test = [], []
    for r in recordings:
        edges = _best_blocks(r, holdout)
        for a, s, b in edges:
            if s - a < 100 or b - s < 100:
                raise FitError(f"{r.label}: too short to hold out {holdout:.0%} ({r.n} samples); record longer")
            train.append((r, a, s))
            test.append((r, s, b))
    return Split(train, test, [(r, 0, r.n) for r in recordings])


def _blocks(r: Recording, holdout: float, n_blocks: int) -> list[tuple[int, int, int]]:
    edges = np.linspace(0, r.n, n_blocks + 1).round().astype(int)
    return [(int(a), int(a + round((b - a) * (1.0 - holdout))), int(b)) for a, b in zip(edges[:-1], edges[1:])]


def _best_blocks(r: Recording, holdout: float) -> list[tuple[int, int, int]]:
    """The block layout whose held-out part is most like its training part (ties: fewer blocks)."""
    moving = np.abs(r.qd) > max(5.0 * noise_level(r.qd), 0.05)
    speed = np.abs(r.qd)
    rate = np.abs(np.diff(r.tau_cmd, prepend=r.tau_cmd[0]))
    scale_speed, scale_rate = float(np.mean(speed)) or 1.0, float(np.mean(rate)) or 1.0
    best = None
    for n_blocks in range(1, max(1, min(MAX_SPLIT_BLOCKS, int(r.duration // SPLIT_BLOCK_S))) + 1):
        layout = _blocks(r, holdout, n_blocks)
        held = np.zeros(r.n, bool)
        for _, s, b in layout:
            held[s:b] = True
        if held.all() or not held.any():
            continue
        score = (
            abs(moving[held].mean() - moving[~held].mean())
            + abs(speed[held].mean() - speed[~held].mean()) / scale_speed
            + abs(rate[held].mean() - rate[~held].mean()) / scale_rate
        )
        if best is None or score < best[0] - 1e-9:
            best = (score, layout)
    return best[1] if best else _blocks(r, holdout, 1)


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
    white_train: float = math.nan  # prewhitened residual energies (the likelihood under the noise model)
    white_test: float = math.nan
    residual_train: tuple[np.ndarray, np.ndarray] | None = None  # (residual, zero where unused; segment starts)
    residual_test: tuple[np.ndarray, np.ndarray] | None = None

    def rescore(self, noise: NoiseModel | None) -> None:
        """Recompute the prewhitened energies under another noise model."""
        self.white_train = _white_energy(*self.residual_train, noise)
        self.white_test = _white_energy(*self.residual_test, noise)

    def residual_segments(self) -> list[np.ndarray]:
        """The training and held-out residuals, one array per segment (for the noise model)."""
        out = []
        for r, starts in (self.residual_train, self.residual_test):
            out += [x[x != 0.0] for x in np.split(r, starts[1:])]
        return out

    @property
    def name(self) -> str:
        return "+".join(e.name for e in self.effects) or "coulomb_viscous"

    @property
    def bic(self) -> float:
        return self.n_train * math.log(self.white_train / self.n_train) + self.k * math.log(self.n_train)


def candidate_model(effects: Sequence[Effect]) -> RotorModel:
    return ComposedModel(effects) if effects else CoulombViscous()


def _free_names(model: RotorModel, effects: Sequence[Effect]) -> list[str]:
    fixed = {n for e in effects for n in e.integer}
    return [n for n in model.parameter_names() if n not in fixed]


def _rss(problem: OutputErrorProblem, values: Mapping[str, float]) -> float:
    v = problem.simulate(values)
    w = problem.data["w"] > 0
    return float(np.sum((v - problem.data["y"])[w] ** 2))


def _masked_residual(problem: OutputErrorProblem, values: Mapping[str, float]) -> tuple[np.ndarray, np.ndarray]:
    """(simulated - measured velocity, zero on unused samples; the segment starts) of ``problem``."""
    w = problem.data["w"] > 0
    r = np.where(w, problem.simulate(values) - problem.data["y"], 0.0)
    return r, np.flatnonzero(problem.data["reset"] > 0)


def _white_energy(residual: np.ndarray, starts: np.ndarray, noise: NoiseModel | None) -> float:
    """Energy of the residual's innovations under ``noise`` (the filter restarts at every segment)."""
    if noise is None:
        return float(residual @ residual)
    used = residual != 0.0
    white = noise.prewhiten(residual, starts)
    return float(np.sum(white[used] ** 2))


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
    res_train, res_test = _masked_residual(prob, values), _masked_residual(test, values)
    cand = Candidate(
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
        residual_train=res_train,
        residual_test=res_test,
    )
    cand.rescore(split.noise)
    return cand


def delay_scan(base: Mapping[str, float], split: Split, lower: float, upper: float, step: float) -> list[float]:
    """Delays [s] on a grid from ``lower`` to ``upper``, best first, by the training residual energy.

    The nominal parameters stay at the baseline's values: a free run of the recorded command,
    delayed by each grid value, is compared with the measured velocity. The output-error
    profile over the delay is what the fit then refines from the best grid points.
    """
    model = ComposedModel([Latency(lower, upper)])
    prob = OutputErrorProblem(model, split.train, ["delay"], dict(base))
    grid = np.arange(lower, upper + 1e-12, step)
    rss = np.array([_rss(prob, {**base, "delay": float(d)}) for d in grid])
    local = [i for i in range(grid.size) if rss[i] <= rss[max(i - 1, 0)] and rss[i] <= rss[min(i + 1, grid.size - 1)]]
    return [float(grid[i]) for i in sorted(local, key=lambda i: rss[i])]


@dataclass(frozen=True)
class DelayScan:
    """The starts of the latency candidate, made in the worker by an output-error delay scan (latency_job)."""

    base: Mapping[str, float]  # the baseline's J, Dc, Dv
    ee_starts: list[dict]  # equation-error starts, kept where they fall inside the bracket
    dt: float  # median sample period [s]


def _job(args) -> Candidate:
    effect, starts, n_fit, max_iter, _snr, split = args
    floor = effect.min_delay
    if isinstance(starts, DelayScan):
        floor = -3.0 * starts.dt  # the scan's lowest delay: the bracket may move, never below it
        effect, starts = latency_job(starts, split, floor)
    cand = score_candidate([effect], starts, split, n_fit=n_fit, max_iter=max_iter, tol=CANDIDATE_TOL)
    if effect.name == "latency":
        cand = _follow_delay(cand, split, max_iter, floor)
    return cand


def latency_job(scan: DelayScan, split: Split, lowest: float) -> tuple[Effect, list[dict]]:
    """Bracket the delay by an output-error scan (from ``lowest`` to 60 ms), then start there.

    The fit's delay stays within a few milliseconds of the best scanned value, so its lag stack stays
    short; the equation-error estimate is kept as a further start when it falls inside the bracket.
    """
    scanned = delay_scan(scan.base, split, lowest, LATENCY_SCAN_MAX, min(0.001, scan.dt / 2))
    d0 = scanned[0] if scanned else 0.0
    half = max(LATENCY_BRACKET, scan.dt)
    effect = Latency(max(lowest, d0 - half), d0 + half)
    candidates = [d0] + [d for d in scanned[1:3] if abs(d - d0) < half] + [s["delay"] for s in scan.ee_starts]
    starts = [
        {**scan.base, "delay": min(max(d + dd, effect.min_delay), effect.max_delay)}
        for d in candidates
        if effect.min_delay <= d <= effect.max_delay
        for dd in (-0.001, 0.0, 0.001)
    ]
    return effect, starts


def _follow_delay(cand: Candidate, split: Split, max_iter: int, floor: float, moves: int = 4) -> Candidate:
    """Move the delay bracket (never below ``floor``) while the fitted delay sits on one of its bounds.

    The scan that places the bracket runs with the nominal parameters of the fit without delay, which
    absorb part of a long delay (a larger inertia looks like a later response), so the joint fit may
    want a delay past the bracket; it is refitted around the bound it reached.
    """
    for _ in range(moves):
        effect = cand.effects[0]
        d, lo, hi = cand.values["delay"], effect.min_delay, effect.max_delay
        half = 0.5 * (hi - lo)
        at_upper = d >= hi - 0.02 * half
        at_lower = d <= lo + 0.02 * half and lo > floor
        if not (at_upper or at_lower):
            break
        moved = Latency(max(floor, d - half), d + half)
        cand = score_candidate(
            [moved], [{**cand.values, "delay": d}], split, n_fit=1, max_iter=max_iter, tol=CANDIDATE_TOL
        )
    return cand


def run_candidates(jobs: list, split: Split, workers: int) -> list[Candidate]:
    """Fit the candidates, on ``workers`` processes (fork) when there is more than one."""
    args = [(*job, split) for job in jobs]
    # the heaviest first, so the workers finish together
    order = sorted(range(len(args)), key=lambda i: -len(args[i][0].parameters) * args[i][2])
    done = dict(zip(order, parallel_map(_job, [args[i] for i in order], workers)))
    return [done[i] for i in range(len(args))]


def _joint_job(args) -> Candidate:
    effects, start, split, max_iter = args
    return score_candidate(effects, [start], split, n_fit=1, max_iter=max_iter, tol=CANDIDATE_TOL)


def _screen_job(args) -> tuple[float, dict[str, float]]:
    effects, start, split, max_iter = args
    model = candidate_model(effects)
    integer = [n for e in effects for n in e.integer]
    start = clip_to_bounds(model, {k: float(start[k]) for k in model.parameter_names()})
    prob = OutputErrorProblem(model, split.train, _free_names(model, effects), {n: start[n] for n in integer})
    values, _ = prob.solve(start, max_iter=max_iter, tol=CANDIDATE_TOL)
    return _rss(prob, values), values


def screen_joint(jobs: list[tuple[list[Effect], dict]], split: Split, workers: int, max_iter: int) -> list[tuple]:
    """Short training fits of effect lists: (training residual energy, values) each, no held-out scoring."""
    return parallel_map(_screen_job, [(effects, start, split, max_iter) for effects, start in jobs], workers)


def fit_joint(
    jobs: list[tuple[list[Effect], dict]], split: Split, workers: int, max_iter: int = CANDIDATE_ITERATIONS
) -> list[Candidate]:
    """Joint fits of effect lists from one start each, on ``workers`` processes when there are several."""
    return parallel_map(_joint_job, [(effects, start, split, max_iter) for effects, start in jobs], workers)


_POOL = None  # the worker processes of the running diagnosis (worker_pool), if any


@contextlib.contextmanager
def worker_pool(workers: int):
    """Keep ``workers`` forked processes for the parallel steps inside the block (none for one worker)."""
    global _POOL
    if workers <= 1 or _POOL is not None:
        yield
        return
    import multiprocessing as mp
    from concurrent.futures import ProcessPoolExecutor

    with ProcessPoolExecutor(max_workers=workers, mp_context=mp.get_context("fork")) as pool:
        _POOL = pool
        try:
            yield
        finally:
            _POOL = None


def parallel_map(fn, args: list, workers: int) -> list:
    """``[fn(a) for a in args]`` on ``workers`` processes when there are several (``fn`` at module level).

    Uses the pool of an enclosing :func:`worker_pool`, else forks one for this call.
    """
    if workers <= 1 or len(args) < 2:
        return [fn(a) for a in args]
    if _POOL is not None:
        return list(_POOL.map(fn, args))
    with worker_pool(workers):
        return list(_POOL.map(fn, args))


def clip_to_bounds(model: RotorModel, values: Mapping[str, float]) -> dict[str, float]:
    return {
        n: float(np.clip(values[n], model.parameter(n).lower, model.parameter(n).upper))
        for n in model.parameter_names()
    }
