"""The output-error fit of inertia and friction (CasADi/Ipopt), breakaway detection, the fit report and plots."""

from sysid.fit.batch import fit_files
from sysid.fit.problem import FitResult, fit_recordings
from sysid.fit.report import read_report, write_report

__all__ = ["FitResult", "fit_files", "fit_recordings", "read_report", "write_report"]
