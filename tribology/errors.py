"""Errors that the command line turns into one-line messages and a non-zero exit.

They sit in the lowest layer so that every package raises the same types: tribology for physical
descriptions out of range, sysid for recordings, fits and hardware, and every layer above.
"""


class BallbotError(Exception):
    """Base class: the message is shown to the user as one line, without a traceback."""

    exit_code = 2


class ParameterError(BallbotError, ValueError):
    """A physical description (a bench rig, a parameter value) is out of its range; also a ValueError."""


class RecordingError(BallbotError):
    """A recording is missing, malformed or physically implausible."""


class FitError(BallbotError):
    """A fit cannot be done on the given data (and the message says why)."""


class ReportError(BallbotError):
    """A fit report or other JSON artefact is malformed."""


class HardwareError(BallbotError):
    """A bus or motor problem (fault bit, watchdog, limit) that stopped an experiment."""

    exit_code = 3


class SolverError(BallbotError):
    """A numerical solver failed on data that passed the input checks; the message says what to try."""

    exit_code = 3
