"""Covariance of a servo fit's parameters: the encoder's quantisation by dwell, the rest by a jackknife.

A servo's angle is read from an encoder of ``step`` [rad] per count. Its rounding error is not white noise:
while the arm rests or turns slowly the recorded count stays the same for tens to hundreds of samples and
the error stays (nearly) the same, and the same rests recur in every log of a trajectory, so a residual-based
estimate (Gauss-Newton, Newey-West, a jackknife) cannot see the bias it leaves once the fit has absorbed it.
Here it is modelled: the error is uniform over one count (variance step^2/12), one value per *dwell*
(consecutive samples of a recording at one recorded count), independent between dwells, and it moves the
least-squares parameters by (J'J)^-1 J' e. The rest (the simulated angle's drift under the register noise of
the replayed inputs, coloured over the loop's response) is taken from the residuals by the delete-one-group
jackknife, linearised, over whole recordings (or blocks of :data:`BATCH_S` when there are few recordings).
The covariance is the sum of the two.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np
from scipy.stats import t as student_t

from tribology.errors import FitError

BATCH_S = 1.0  # s, a jackknife block within a recording (when there are few recordings)
MIN_RECORDING_GROUPS = 6  # recordings for the jackknife to leave out whole recordings
MIN_BLOCKS = 4  # blocks at least (of equal sample counts when the recordings are short)


def dwell_index(q: Sequence[np.ndarray]) -> np.ndarray:
    """Dwell number of every sample of the recordings' angles ``q`` [rad] concatenated (a new dwell at each count
    change and at each recording's start)."""
    new = [np.r_[True, np.diff(np.asarray(x, float)) != 0.0] for x in q]
    return np.cumsum(np.concatenate(new)) - 1


def batch_index(t: Sequence[np.ndarray], block_s: float = BATCH_S) -> np.ndarray:
    """Block number of every sample: blocks of ``block_s`` [s] from each recording's start (a last short block
    joins the one before it)."""
    out, first = [], 0
    for x in t:
        x = np.asarray(x, float) - float(x[0])
        m = max(int(math.floor((x[-1] + 1e-9) / block_s)), 1)
        out.append(first + np.minimum(np.floor(x / block_s).astype(int), m - 1))
        first += m
    return np.concatenate(out)


def _grouped_outer(a: np.ndarray, groups: np.ndarray) -> np.ndarray:
    """Sum over groups of s s' with s the group's column sum of ``a`` (k, n)."""
    sums = np.stack([np.bincount(groups, row, minlength=int(groups.max()) + 1) for row in a])
    return sums @ sums.T


def jackknife_covariance(r: np.ndarray, J: np.ndarray, groups: np.ndarray) -> np.ndarray:
    """Delete-one-group jackknife covariance of least-squares parameters, linearised: leaving group g out moves
    them by one Gauss-Newton step, (J'J - Jg'Jg)^-1 Jg' rg (the estimate's residuals ``r`` are orthogonal to ``J``);
    the covariance is (G-1)/G times the sum of the steps' outer products (without a group that alone identifies
    a parameter, the least-norm step)."""
    G = int(groups.max()) + 1
    JtJ = J.T @ J
    steps = []
    for g in range(G):
        Jg, rg = J[groups == g], r[groups == g]
        rest = JtJ - Jg.T @ Jg
        steps.append(np.linalg.lstsq(rest, Jg.T @ rg, rcond=None)[0])
    D = np.array(steps)
    return D.T @ D * (G - 1) / G


def servo_covariance(
    r: np.ndarray, J: np.ndarray, q: Sequence[np.ndarray], t: Sequence[np.ndarray], step: float
) -> tuple[np.ndarray, float, float]:
    """(covariance of least-squares parameters in the units of J's columns, residual std [rad], the factor z of
    a 95 % interval value +- z*std: Student's t with G - 1 degrees of freedom for the jackknife's G groups).

    ``r`` (n,) the residuals q_sim - q and ``J`` (n, k) their Jacobian at the estimate, over the recordings
    whose recorded angles ``q`` [rad] and times ``t`` [s] are given in the same order; ``step`` [rad] the
    encoder's count. The groups are the recordings when there are :data:`MIN_RECORDING_GROUPS` or more, else
    blocks of :data:`BATCH_S` (at least :data:`MIN_BLOCKS`). FitError when J'J is singular.
    """
    n, k = J.shape
    try:
        A = np.linalg.solve(J.T @ J, J.T)  # parameter change per unit error at each sample
    except np.linalg.LinAlgError:
        raise FitError("parameters are not identifiable from this data (singular Gauss-Newton matrix)") from None
    cov_q = _grouped_outer(A, dwell_index(q)) * step**2 / 12.0
    if len(q) >= MIN_RECORDING_GROUPS:
        groups = np.concatenate([np.full(len(x), i) for i, x in enumerate(q)])
    else:
        groups = batch_index(t)
        if groups.max() + 1 < MIN_BLOCKS:  # short logs: equal blocks of samples
            groups = np.arange(n) * MIN_BLOCKS // n
    cov_j = jackknife_covariance(r, J, groups)
    z = float(student_t.ppf(0.975, max(int(groups.max()), 1)))
    return cov_q + cov_j, math.sqrt(float(r @ r) / max(n - k, 1)), z
