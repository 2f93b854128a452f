"""Decision thresholds of the diagnosis (BIC margin, noise-relative excess, detectability)."""

from __future__ import annotations

import math

TWO_PI = 2.0 * math.pi


BIC_MARGIN = 10.0  # required BIC improvement on the training part


EXPLAINED_EXCESS = 0.25  # remaining excess variance (fraction of noise variance) still called "explained"


STRUCTURED_EXCESS = 0.15  # baseline excess variance above which a residual counts as structured


DETECTABLE_SNR = 25.0  # sum(dv^2)/sigma^2 a typical-size effect must reach to be testable


MAX_EFFECTS = 3


CANDIDATE_TOL = 1e-7  # Ipopt tolerance of the candidate fits (scores compare residual energies)


CANDIDATE_ITERATIONS = 50  # Ipopt iterations per candidate fit (Gauss-Newton converges in 10-30 where it converges)


MIN_RELATIVE_GAIN = 0.02  # an accepted effect must cut the held-out residual energy by at least 2 %


SPLIT_BLOCK_S = 5.0  # the time split cuts recordings into equal blocks of at least this length [s] ...


MAX_SPLIT_BLOCKS = 8  # ... and at most this many; the last holdout fraction of each block is held out


LATENCY_SCAN_MAX = 0.06  # longest command delay the diagnosis scans for [s]


LATENCY_BRACKET = 0.006  # the delay fit stays within this of the best scanned delay [s] (at least one sample)


TIMING_OFFSET_SAMPLES = 0.25  # a fitted delay below -0.25 samples is reported as a timing offset of the log


NOISE_PASSES = 3  # selections under a re-estimated noise model, at most


PREDICTABLE_RESIDUAL = 0.05  # held-out share of the residual torque that named terms predict: above it, structured


MIN_EFFECT_SIZE = 0.05  # an accepted effect is at least 5 % of its typical-size probe (e.g. 0.25 ms of delay)


SCREEN_ITERATIONS = 5  # a forward-selection step screens every joint model with this many Ipopt iterations ...


SCREEN_KEEP = 1  # ... and fits the best this many fully
