"""CAN side of the toolkit: RobStride protocol codec, emulated motors, experiment runner, log import."""

from .protocol import SCALES, CommType, Fault, Mode, ScaleTable, scale_for

__all__ = ["SCALES", "CommType", "Fault", "Mode", "ScaleTable", "scale_for"]
