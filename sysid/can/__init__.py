"""CAN side of the toolkit: the RobStride protocol codec and emulated motors on python-can's virtual bus."""

from sysid.can.protocol import SCALES, CommType, Fault, Mode, ScaleTable, scale_for

__all__ = ["SCALES", "CommType", "Fault", "Mode", "ScaleTable", "scale_for"]
