"""Robot recordings as CSV: ``# key: value`` metadata lines, a header of column names, one row per control step.

The same reader takes other text logs (``.txt``): the column map's ``sep`` names their separator
(``whitespace``, ``tab``, ``semicolon``, ...; default comma).

Column names: :mod:`robot_sysid.recording.columns`; a foreign log is read through a column map.
Format: docs/recording-format.md, "Robot recordings". SI units, radians.
"""

from __future__ import annotations

import csv
import io
import json
import re
import warnings
from collections.abc import Callable, Mapping
from pathlib import Path

import numpy as np
import pandas as pd

from robot_sysid.recording.checks import Table, build_recording
from robot_sysid.recording.columns import ColumnMap, as_column_map
from robot_sysid.recording.recording import RobotRecording, columns_of, writable_meta
from sysid.provenance import sha256_file
from sysid.recording.csv_file import parse_header_meta
from sysid.recording.text_file import read_text
from tribology.errors import RecordingError

__all__ = ["read_robot_csv", "write_robot_csv"]


def read_robot_csv(path: str | Path, columns: str | Path | ColumnMap | Mapping | None = None) -> RobotRecording:
    """A robot recording from CSV (a native file, or a foreign log through the column map ``columns``)."""
    path = Path(path)
    cmap = as_column_map(columns)
    lines = read_text(path, "CSV").splitlines()
    header_meta = parse_header_meta([ln for ln in lines if ln.startswith("#")])
    body_lines = [i + 1 for i, ln in enumerate(lines) if ln.strip() and not ln.startswith("#")]
    if not body_lines:
        raise RecordingError(f"{path}: empty file (no header, no samples)")
    delimiter = cmap.delimiter
    header = lines[body_lines[0] - 1]
    try:
        names = _cells(header, delimiter)
    except csv.Error as exc:
        raise RecordingError(f"{path}: cannot parse the CSV header ({exc})") from None
    repeated = sorted({c for c in names if c and names.count(c) > 1})
    if repeated:
        raise RecordingError(f"{path}: column(s) {', '.join(repeated)} appear more than once in the header")
    if len(body_lines) == 1:
        raise RecordingError(f"{path}: header only, no samples")
    body = "\n".join(lines[i - 1] for i in body_lines)
    try:
        df = _parse(body, lambda: _longer_row(lines, body_lines, len(names), delimiter), path, delimiter)
    except (pd.errors.ParserError, ValueError) as exc:
        first = str(exc).strip().splitlines()[0] if str(exc).strip() else type(exc).__name__

        def file_line(m: re.Match) -> str:  # pandas counts the lines it was given: name the file's line
            k = int(m.group(1))
            return f"file line {body_lines[k - 1]}" if 0 < k <= len(body_lines) else m.group(0)

        detail = re.sub(r"line (\d+)", file_line, first)
        raise RecordingError(f"{path}: cannot parse CSV ({detail})") from None
    df.columns = [str(c).strip() for c in df.columns]
    file_lines = np.asarray(body_lines[1:], dtype=int)
    if len(df) != file_lines.size:
        raise RecordingError(
            f"{path}: {file_lines.size} data lines but {len(df)} rows parsed (a quoted field spanning lines?)"
        )

    def sample(k: int) -> str:
        return f"sample {k} (file line {int(file_lines[k])})"

    def get(column: str, label: str) -> np.ndarray:
        cells = np.char.strip(df[column].to_numpy(dtype=str))
        try:  # numpy parses like float(): exact, and nan/inf are numbers (the finite check names them)
            return np.where(cells == "", "nan", cells).astype(float)
        except ValueError:
            for k, cell in enumerate(cells):
                try:
                    float(cell or "nan")
                except ValueError:
                    raise RecordingError(f"{path}: {label} at {sample(k)} is not a number ({str(cell)!r})") from None
            raise  # pragma: no cover - numpy and float() agree

    hint = _separator_hint(header, names, cmap.sep)
    table = Table(str(path), [c for c in df.columns if c], len(df), get, sample, hint)
    meta = {**header_meta, **cmap.meta}
    return build_recording(table, cmap, meta, str(path), sha256_file(path), [])


def _cells(line: str, delimiter: str | None) -> list[str]:
    """The stripped cells of one line; ``delimiter`` None: split at runs of whitespace."""
    if delimiter is None:
        return line.split()
    return [c.strip() for c in next(csv.reader([line], delimiter=delimiter))]


_SEP_GUESS = (("tab", "\t"), ("semicolon", ";"), ("comma", ","), ("|", "|"), ("whitespace", None))


def _separator_hint(header: str, names: list[str], sep: str) -> str:
    """When the header read with ``sep`` gives one column that another separator splits into several, the hint
    naming that separator (for the missing-column message); else empty."""
    if len(names) > 1:
        return ""
    for name, delimiter in _SEP_GUESS:
        if name != sep and len(_cells(header, delimiter)) >= 3:
            return (
                f"the header reads as one column with sep {sep}: the file looks {name}-separated; set "
                f'"sep": "{name}" in the column map (--columns)'
            )
    return ""


def _parse(body: str, longer: Callable[[], str | None], path: Path, delimiter: str | None = ",") -> pd.DataFrame:
    """The table of ``body`` as strings; a row with non-empty cells past the header's (which pandas drops with a
    ParserWarning when index_col=False) is refused, as ``longer()`` names it. ``delimiter`` None: whitespace."""

    def read() -> pd.DataFrame:
        sep = r"\s+" if delimiter is None else delimiter
        return pd.read_csv(
            io.StringIO(body), sep=sep, skipinitialspace=True, index_col=False, dtype=str, keep_default_na=False
        )

    with warnings.catch_warnings():
        warnings.simplefilter("error", pd.errors.ParserWarning)
        try:
            return read()
        except pd.errors.ParserWarning:
            message = longer()
    if message:
        raise RecordingError(f"{path}: {message}")
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", pd.errors.ParserWarning)  # only empty trailing cells: no data dropped
        return read()


def _longer_row(lines: list[str], body_lines: list[int], width: int, delimiter: str | None = ",") -> str | None:
    """The first data line with non-empty cells past the header's ``width``, named (pandas would drop them with
    index_col=False, or fail naming a line it counts itself), else None (trailing empty cells are no data)."""
    for i in body_lines[1:]:
        line = lines[i - 1]
        if delimiter is not None and line.count(delimiter) < width:  # fast path: at most width cells
            continue
        try:
            cells = line.split() if delimiter is None else next(csv.reader([line], delimiter=delimiter))
        except csv.Error:
            continue  # pandas names the line
        if len(cells) > width and any(c.strip() for c in cells[width:]):
            return f"file line {i} has {len(cells)} cells, the header {width}; a row longer than the header"
    return None


def write_robot_csv(rec: RobotRecording, path: str | Path) -> Path:
    """Write ``rec`` as a native robot CSV (``# key: value`` metadata, then the columns; floats exact)."""
    path = Path(path)
    cols = columns_of(rec)
    names = list(cols)
    data = np.stack([cols[c] for c in names], axis=1).tolist()
    with open(path, "w", newline="") as f:
        for key, value in writable_meta(rec.meta, rec.derived).items():
            f.write(f"# {key}: {json.dumps(value, sort_keys=True)}\n")
        writer = csv.writer(f, lineterminator="\n")
        writer.writerow(names)
        f.writelines(",".join(map(repr, row)) + "\n" for row in data)
    return path
