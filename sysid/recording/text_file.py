"""Reading a recording's text or JSON file with one-line errors: missing, a directory, not UTF-8, not JSON.

A byte-order mark is dropped (it is not part of the first line). Every error is a
:class:`~tribology.errors.RecordingError` that starts with the path.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

from tribology.errors import RecordingError


def read_text(path: Path, kind: str) -> str:
    """The text of the ``kind`` file at ``path`` (``kind`` names it in errors, e.g. ``"CSV"``)."""
    if not path.exists():
        raise RecordingError(f"{path}: no such file")
    if path.is_dir():
        raise RecordingError(f"{path}: is a directory, expected a {kind} file")
    try:
        return path.read_bytes().decode("utf-8-sig")
    except UnicodeDecodeError:
        raise RecordingError(f"{path}: not a UTF-8 text {kind} file") from None


def read_json(path: Path, not_utf8: str, not_json: str) -> Any:
    """The parsed JSON of the file at ``path``, which exists and is a file.

    ``not_utf8`` is the error after ``"<path>: "`` for bytes that are not UTF-8; ``not_json`` the one for
    a syntax error, a format string that may name the decoder's ``{msg}``, ``{lineno}`` and ``{colno}``.
    """
    try:
        return json.loads(path.read_bytes().decode("utf-8-sig"))
    except UnicodeDecodeError:
        raise RecordingError(f"{path}: {not_utf8}") from None
    except json.JSONDecodeError as exc:
        detail = not_json.format(msg=exc.msg, lineno=exc.lineno, colno=exc.colno)
        raise RecordingError(f"{path}: {detail}") from None
