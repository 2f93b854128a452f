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


MIN_RELATIVE_GAIN = 0.02  # an accepted effect must cut the held-out residual energy by at least 2 %
