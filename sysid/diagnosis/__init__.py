"""Motor diagnosis: locate the sim-vs-real mismatch, test candidate effects, select them on held-out data.

Modules in pipeline order: ``scoring`` (time split, one candidate's fit and score),
``residuals`` (where the residual lives), ``testability`` (what a recording can test),
``starts`` (starting points of the candidate fits), ``selection`` (the greedy selection and
the verdict), ``plots``. Thresholds are in ``thresholds``.
"""

from sysid.diagnosis.selection import Diagnosis, diagnose

__all__ = ["Diagnosis", "diagnose"]
