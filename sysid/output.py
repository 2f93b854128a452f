"""Writing artefacts: JSON-safe values and a headless matplotlib (for every layer that writes reports or plots)."""

from __future__ import annotations

import json
import math
import os
import tempfile
from pathlib import Path
from typing import Any


def jsonable(x: Any) -> Any:
    """``x`` with numpy scalars as Python numbers, tuples as lists, dict keys as strings, NaN/inf as None."""
    if isinstance(x, dict):
        return {str(k): jsonable(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [jsonable(v) for v in x]
    if hasattr(x, "item"):
        x = x.item()
    if isinstance(x, float) and not math.isfinite(x):
        return None
    return x


def pyplot():
    """``matplotlib.pyplot`` on the headless Agg backend (imported on first use: reports need no display)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def save_figure(fig: Any, path: Path) -> Path:
    """Lay out ``fig``, write it to ``path`` (PNG at 110 dpi) and close it; returns ``path``."""
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    pyplot().close(fig)
    return path


def write_atomic(path: str | Path, text: str) -> Path:
    """Write ``text`` to ``path`` through a temporary file in the same folder, renamed over it once complete.

    Parents are created. A crash or a full disk leaves the old file (or none), never half of the new one;
    the rename replaces the directory entry, so a hard link to the old file keeps the old contents.
    """
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".partial", dir=path.parent)
    try:
        with os.fdopen(fd, "w", encoding="utf-8") as fh:
            fh.write(text)
            fh.flush()
            os.fsync(fh.fileno())
        os.chmod(tmp, 0o666 & ~_umask())
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise
    return path


def write_json(path: str | Path, data: Any) -> Path:
    """Write ``data`` (made :func:`jsonable`) as indented JSON and a newline, atomically (:func:`write_atomic`)."""
    return write_atomic(path, json.dumps(jsonable(data), indent=2) + "\n")


def _umask() -> int:
    """The process umask (read by setting and restoring it): mkstemp makes 0600 files, plain writes 0666 & ~umask."""
    mask = os.umask(0)
    os.umask(mask)
    return mask
