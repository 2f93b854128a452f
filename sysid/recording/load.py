"""Load recordings from any supported file into :class:`~sysid.recording.Recording` objects."""

from __future__ import annotations

from pathlib import Path

from sysid.recording.base import Recording
from sysid.recording.sanity import MIN_SAMPLES, time_holes
from tribology.errors import RecordingError

CAN_LOG_SUFFIXES = (".asc", ".blf", ".log", ".trc")


def load_recordings(paths: str | Path | list[str | Path]) -> list[Recording]:
    """Read CSV, MCAP, BAM-style JSON servo logs or foreign python-can logs; one Recording per motor per file
    (and per piece between time holes: see :func:`split_at_holes`)."""
    if isinstance(paths, (str, Path)):
        paths = [paths]
    out: list[Recording] = []
    for raw in paths:
        out.extend(piece for rec in _read_one(Path(raw)) for piece in split_at_holes(rec))
    return out


def split_at_holes(rec: Recording) -> list[Recording]:
    """``rec`` cut at its time holes (pauses, lost connections, corrupt time stamps; sanity.time_holes),
    again within each piece until none has a hole, pieces under the minimum sample count left out.
    Each piece records the split in ``pieces``, so the reports warn about it; a recording without holes
    comes back unchanged."""
    spans, holes_s, dropped = [(0, rec.n)], [], 0
    done: list[tuple[int, int]] = []
    while spans:
        a, b = spans.pop(0)
        cuts = time_holes(rec.t[a:b]) + a
        if not cuts.size:
            if b - a >= MIN_SAMPLES:
                done.append((a, b))
            else:
                dropped += 1
            continue
        holes_s += [float(rec.t[c] - rec.t[c - 1]) for c in cuts]
        bounds = [a, *cuts.tolist(), b]
        spans[:0] = list(zip(bounds[:-1], bounds[1:], strict=True))
    if not holes_s or not done:
        return [rec]  # no hole, or nothing usable: validate() names the first hole
    done.sort()
    out = []
    for k, (a, b) in enumerate(done, 1):
        piece = rec.slice(a, b)
        piece.pieces = {"piece": k, "of": len(done), "holes_s": holes_s, "dropped": dropped, "first": a}
        out.append(piece)
    return out


def _read_one(path: Path) -> list[Recording]:
    """The recordings of one file, by its suffix."""
    suffix = path.suffix.lower()
    if not path.exists():
        raise RecordingError(f"{path}: no such file")
    if suffix == ".csv":
        from sysid.recording.csv_file import read_csv

        return read_csv(path)
    if suffix == ".mcap":
        from sysid.recording.mcap_file import read_mcap

        return [r.prefer_device_time() for r in read_mcap(path)]
    if suffix == ".json" or path.name.lower().endswith(".json.gz"):  # a servo log, plain or gzip-compressed
        from sysid.recording.bam_json import read_bam_json

        return read_bam_json(path)
    if suffix in CAN_LOG_SUFFIXES:
        from sysid.recording.can_log import import_can_log

        return [r.prefer_device_time() for r in import_can_log(path)]
    raise RecordingError(
        f"{path}: unknown recording type {suffix or '(no suffix)'}; expected .csv, .mcap, .json(.gz) (servo log) or "
        + ", ".join(CAN_LOG_SUFFIXES)
    )
