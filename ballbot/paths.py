"""Output paths checked before any work starts: one line naming the option, never a late internal error."""

from __future__ import annotations

import os
from collections.abc import Iterable, Sequence
from pathlib import Path

from tribology.errors import BallbotError


class OutputPathError(BallbotError):
    """An output option names a path that cannot be written as asked."""


def _parent_ready(path: Path, option: str) -> None:
    parent = path.parent if str(path.parent) else Path(".")
    existing = parent
    while not existing.exists():  # the first existing ancestor must be a writable directory
        existing = existing.parent
    if not existing.is_dir():
        raise OutputPathError(f"{option} {path}: {existing} is a file, not a directory")
    if not os.access(existing, os.W_OK | os.X_OK):
        raise OutputPathError(f"{option} {path}: {existing} is not writable")


PathArg = str | os.PathLike | Sequence[str | os.PathLike] | None  # one path, several (a positional list), or none


def _named(items: Iterable[tuple[str, PathArg]]) -> list[tuple[str, Path]]:
    """``(what, path)`` pairs, one per given path (a list gives one pair each; None and "" give none)."""
    out = []
    for what, value in items:
        values = value if isinstance(value, (list, tuple)) else [value]
        out.extend((what, Path(v)) for v in values if v)
    return out


def same_file(a: Path, b: Path) -> bool:
    """Whether ``a`` and ``b`` name one file: the same resolved path (symbolic links followed), or, when both
    exist, the same device and inode (hard links)."""
    if a.resolve() == b.resolve():
        return True
    try:
        sa, sb = a.stat(), b.stat()
    except OSError:
        return False
    return (sa.st_dev, sa.st_ino) == (sb.st_dev, sb.st_ino)


def distinct_outputs(outputs: Iterable[tuple[str, PathArg]], inputs: Iterable[tuple[str, PathArg]] = ()) -> None:
    """Refuse, before any work, an output that is one of the inputs or another output of the same command.

    ``outputs``: ``(option, path)`` of every file or folder the command writes (e.g. ``("--json", args.json)``);
    ``inputs``: ``(what, path)`` of every file it reads (e.g. ``("input recording", args.recordings)``).
    Paths are compared by :func:`same_file`; the first clash is one line naming both (OutputPathError).
    """
    outs, ins = _named(outputs), _named(inputs)
    for i, (option, path) in enumerate(outs):
        for what, other in ins:
            if same_file(path, other):
                shown = "" if str(other) == str(path) else f" {other}"
                raise OutputPathError(
                    f"{option} {path} is the {what}{shown}; it would be overwritten - write to another file"
                )
        for other_option, other in outs[:i]:
            if same_file(path, other):
                raise OutputPathError(
                    f"{option} {path} is also {other_option} {other}; give each output its own file name"
                )


def output_file(path: str | None, option: str, overwrite: bool = True, keep_hint: str = "") -> Path | None:
    """``path`` as a file to write (missing parents are created when writing), or None when not given.

    Refuses a directory, a parent that cannot be created, and with ``overwrite=False`` an existing file
    (``keep_hint`` says how to overwrite it anyway).
    """
    if path is None:
        return None
    p = Path(path)
    if p.is_dir():
        raise OutputPathError(f"{option} {p}: is a directory; give a file name")
    if p.exists() and not overwrite:
        raise OutputPathError(f"{option} {p}: exists; choose a new name" + (f" or {keep_hint}" if keep_hint else ""))
    if p.exists() and not os.access(p, os.W_OK):
        raise OutputPathError(f"{option} {p}: exists and is not writable")
    _parent_ready(p, option)
    return p


def output_dir(path: str | None, option: str) -> Path | None:
    """``path`` as a directory to write into (created when writing), or None when not given."""
    if path is None:
        return None
    p = Path(path)
    if p.exists() and not p.is_dir():
        raise OutputPathError(f"{option} {p}: is a file; give a directory")
    if p.exists():
        if not os.access(p, os.W_OK | os.X_OK):
            raise OutputPathError(f"{option} {p}: is not writable")
    else:
        _parent_ready(p, option)
    return p


def new_recording(path: str | None, overwrite: bool, placeholder: str) -> Path:
    """``--out`` of a recording to write: required (``placeholder`` names it in the message, e.g. REC.mcap), an
    ``.mcap`` name, checked by :func:`output_file` (an existing file only with ``overwrite``); its parent is made."""
    if not path:
        raise BallbotError(f"--out {placeholder} is required (or use --dry-run)")
    out = Path(path)
    if out.suffix.lower() != ".mcap":
        raise BallbotError(f"--out {out} should end in .mcap")
    output_file(path, "--out", overwrite=overwrite, keep_hint="pass --force to overwrite the recording")
    out.parent.mkdir(parents=True, exist_ok=True)  # as gen --out and fit --json do
    return out
