"""SIGINT and SIGTERM as a stop request: whatever runs (a motor experiment, a training) stops cleanly itself."""

from __future__ import annotations

import signal
import threading
from typing import Any


class StopSignals:
    """Context manager that turns SIGINT and SIGTERM into a stop request (``signum``), main thread only.

    The first signal is kept and repeated ones are ignored, so the code that polls ``signum`` can
    finish its clean stop (motors at zero torque, a run saved); SIGKILL still ends the process at once.
    """

    def __init__(self) -> None:
        self.signum: int | None = None
        self._old: dict[int, Any] = {}

    def __enter__(self) -> StopSignals:
        if threading.current_thread() is threading.main_thread():
            for sig in (signal.SIGINT, signal.SIGTERM):
                self._old[sig] = signal.signal(sig, self._handler)
        return self

    def _handler(self, signum: int, frame: Any) -> None:
        if self.signum is None:
            self.signum = signum

    def __exit__(self, *exc: Any) -> None:
        for sig, old in self._old.items():
            signal.signal(sig, old)
        self._old.clear()

    @property
    def name(self) -> str | None:
        """``SIGINT`` or ``SIGTERM`` once one arrived, else None."""
        return signal.Signals(self.signum).name if self.signum is not None else None
