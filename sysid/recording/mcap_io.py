"""MCAP files of JSON messages, the container of the motor (``ballbot log``) and robot recordings.

:class:`JsonMcapWriter` is the streaming writer both recorders build on: zstd chunks of at most
``chunk_size`` bytes, chunk and metadata indexes only (per-message indexes would grow the summary
the writer keeps in memory until close, about twice as fast; readers seek by chunk), metadata
values stored as JSON strings, and at least every ``flush_interval`` seconds the open chunk closed
and the file flushed, so a process killed with SIGKILL leaves a file readable up to its last
flushed chunk. :func:`read_mcap_raw` reads such a file record by record, a cut-off one included.
Message time stamps are ns since the Unix epoch.
"""

from __future__ import annotations

import json
import struct
import time
from collections.abc import Mapping
from pathlib import Path
from typing import Any, BinaryIO

from tribology.errors import RecordingError

_DUMPS = json.JSONEncoder(separators=(",", ":"), allow_nan=False).encode


class JsonMcapWriter:
    """A streaming MCAP file of JSON messages, its header written at once.

    ``start_unix_ns`` (default: now) is the Unix time [ns] of the recording's start. Add the first
    metadata record with :meth:`add_metadata`, register the schemas and channels with
    :meth:`json_schema` and :meth:`json_channel`, write with :meth:`write`, call
    :meth:`maybe_flush` regularly and :meth:`finish` once; after :meth:`finish` writes are ignored.
    """

    def __init__(
        self,
        path: str | Path,
        chunk_size: int,
        flush_interval: float,
        start_unix_ns: int | None,
    ):
        from mcap.writer import CompressionType, IndexType, Writer

        self.path = Path(path)
        self.start_unix_ns = int(time.time_ns() if start_unix_ns is None else start_unix_ns)
        self.flush_interval = float(flush_interval)
        self._file: BinaryIO = open(self.path, "wb")
        self._w = Writer(
            self._file,
            chunk_size=chunk_size,
            compression=CompressionType.ZSTD,
            index_types=IndexType.CHUNK | IndexType.METADATA | IndexType.ATTACHMENT,
        )
        self._w.start(profile="", library="ballbot-sysid")
        self._last_flush = time.perf_counter()
        self._closed = False

    def add_metadata(self, name: str, record: Mapping[str, Any]) -> None:
        """A metadata record ``name``, each value stored as its JSON text."""
        self._w.add_metadata(name, {k: json.dumps(v) for k, v in record.items()})

    def json_schema(self, name: str, schema: Mapping[str, Any]) -> int:
        """Register the JSON schema ``schema`` under ``name``; its id."""
        return self._w.register_schema(name, "jsonschema", json.dumps(schema).encode())

    def json_channel(self, topic: str, schema_id: int, metadata: Mapping[str, str] | None = None) -> int:
        """Register a channel of JSON messages on ``topic``; its id."""
        return self._w.register_channel(topic, "json", schema_id, dict(metadata or {}))

    def write(self, channel: int, log_ns: int, payload: Mapping[str, Any]) -> None:
        """One message (compact JSON, no NaN) at ``log_ns`` [ns since the epoch], also its publish time."""
        if not self._closed:
            self._w.add_message(channel, log_ns, _DUMPS(payload).encode(), log_ns)

    def maybe_flush(self, now: float | None = None) -> None:
        """Close the open chunk and flush the file if ``flush_interval`` [s] has passed (``now``: perf_counter)."""
        now = time.perf_counter() if now is None else now
        if not self._closed and now - self._last_flush >= self.flush_interval:
            self.flush(now)

    def flush(self, now: float | None = None) -> None:
        """Close the open chunk and flush the file to the OS."""
        if self._closed:
            return
        self._w.flush()
        self._last_flush = time.perf_counter() if now is None else now

    def finish(self, end_name: str, end: Mapping[str, Any] | None) -> None:
        """Write the metadata record ``end_name`` (unless ``end`` is None) and the summary; close the file."""
        if self._closed:
            return
        try:
            self._w.flush()
            if end is not None:
                self.add_metadata(end_name, end)
            self._w.finish()
        finally:
            self._closed = True
            self._file.close()

    @property
    def closed(self) -> bool:
        return self._closed


def _json_meta(data: Mapping[str, str]) -> dict[str, Any]:
    out = {}
    for k, v in data.items():
        try:
            out[k] = json.loads(v)
        except (TypeError, ValueError):
            out[k] = v
    return out


def read_mcap_raw(path: str | Path) -> dict[str, Any]:
    """Low-level read: channels, decoded JSON messages per topic, metadata, truncation flag.

    Reads record by record (no summary needed), so a file cut off mid-write is
    read up to its last complete chunk. Raises :class:`RecordingError` for a
    missing file, a non-MCAP file, a CRC mismatch or a file with no data.
    """
    from mcap.exceptions import EndOfFile, InvalidMagic
    from mcap.records import Channel, Footer, Message, Metadata, Schema
    from mcap.stream_reader import CRCValidationError, StreamReader

    path = Path(path)
    if not path.exists():
        raise RecordingError(f"{path}: no such file")
    if path.is_dir():
        raise RecordingError(f"{path}: is a directory, expected an MCAP file")
    if path.stat().st_size < 8:
        raise RecordingError(f"{path}: empty or truncated MCAP (under 8 bytes)")
    channels: dict[int, Channel] = {}
    schemas: dict[int, Schema] = {}
    messages: dict[str, list[dict]] = {}
    metadata: dict[str, dict[str, Any]] = {}
    footer = False
    truncated_reason = ""
    with open(path, "rb") as f:
        reader = StreamReader(f, validate_crcs=True)
        try:
            for rec in reader.records:
                if isinstance(rec, Schema):
                    schemas[rec.id] = rec
                elif isinstance(rec, Channel):
                    channels[rec.id] = rec
                elif isinstance(rec, Message):
                    ch = channels.get(rec.channel_id)
                    if ch is None:
                        raise RecordingError(f"{path}: corrupt MCAP (message on unknown channel {rec.channel_id})")
                    try:
                        messages.setdefault(ch.topic, []).append(json.loads(rec.data))
                    except ValueError:
                        raise RecordingError(f"{path}: corrupt MCAP (message on {ch.topic} is not JSON)") from None
                elif isinstance(rec, Metadata):
                    metadata[rec.name] = _json_meta(rec.metadata)
                elif isinstance(rec, Footer):
                    footer = True
        except InvalidMagic:
            raise RecordingError(f"{path}: not an MCAP file (bad magic bytes)") from None
        except CRCValidationError as exc:
            raise RecordingError(f"{path}: corrupt MCAP ({exc})") from None
        except RecordingError:
            raise
        except (EndOfFile, struct.error, EOFError):
            # A record cut off mid-write (SIGKILL, full disk, copy cut short): keep what came before.
            truncated_reason = f"last record cut off at byte {path.stat().st_size}"
        except Exception as exc:  # decompression errors, absurd record lengths, bad JSON: damaged, not cut off
            first = str(exc).strip().splitlines()[0] if str(exc).strip() else ""
            raise RecordingError(f"{path}: corrupt MCAP ({type(exc).__name__}: {first[:120]})") from None
    if not footer and not truncated_reason:
        truncated_reason = "no footer (file cut off after a complete record)"
    return {
        "channels": channels,
        "schemas": schemas,
        "messages": messages,
        "metadata": metadata,
        "truncated": bool(truncated_reason),
        "truncated_reason": truncated_reason,
    }
