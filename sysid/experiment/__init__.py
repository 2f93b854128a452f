"""Motor experiments: excitation profiles, the CAN runner that records them to MCAP, and synthetic bench runs."""

from sysid.experiment.profiles import make_experiment

__all__ = ["make_experiment"]
