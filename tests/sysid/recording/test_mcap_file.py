"""MCAP writer/reader: round trip, truncation, corruption, bad input through the CLI."""

from __future__ import annotations

import json
import subprocess
import sys

import numpy as np
import pytest

from ballbot.cli import main
from sysid.can import protocol as P
from sysid.recording.load import load_recordings
from sysid.recording.mcap_file import McapRecorder, read_mcap
from sysid.recording.mcap_io import read_mcap_raw
from tribology.errors import RecordingError

RS05 = P.SCALES["rs05"]


def _write(path, n=2000, chunk_size=4096, close=True):
    """A synthetic two-motor recording written through the recorder (no bus)."""
    rec = McapRecorder(
        path,
        [1, 2],
        {"motor_model": "rs05", "scaling": RS05.to_json(), "note": "unit test"},
        chunk_size=chunk_size,
        flush_interval=1e9,
    )
    rng = np.random.default_rng(0)
    truth = {}
    for k in range(n):
        t = k * 0.002
        for m in (1, 2):
            tau = 0.1 * np.sin(t) * m
            qd = float(rng.normal())
            q = 0.01 * k * m
            cmd = P.encode_operation_control(m, RS05, tau)
            tau_q = P.decode_operation_control(cmd, RS05).torque
            rec.command(m, k, t, tau_q, tau)
            rec.frame(t, cmd, "tx")
            fb = P.encode_feedback(m, RS05, q, qd, tau, 25.0, timestamp=100.0 + t)
            dec = P.decode_feedback(fb, RS05)
            rec.frame(t + 3e-4, fb, "rx")
            rec.state(
                m, k, t + 3e-4, 100.0 + t, q, dec.angle, dec.velocity, dec.torque, dec.temp_c, dec.mode, dec.faults
            )
            truth.setdefault(m, []).append((t + 3e-4, tau_q, dec.velocity))
        rec.maybe_flush()
    if close:
        rec.close({"reason": "completed"})
    return truth


def test_round_trip_schemas_and_metadata(tmp_path, record_property):
    path = tmp_path / "r.mcap"
    truth = _write(path)
    recs = read_mcap(path)
    assert [r.motor for r in recs] == ["1", "2"]
    for r in recs:
        t, tau, qd = map(np.array, zip(*truth[int(r.motor)]))
        record_property(f"t_error_{r.motor}", float(np.max(np.abs(r.t - t))))
        record_property(f"t_device_error_{r.motor}", float(np.max(np.abs(r.t_device - (t - 3e-4 + 100.0)))))
        # the stamps come back exactly (measured 0, 2026-12-25): round-off tolerances
        assert np.allclose(r.t, t, rtol=0.0, atol=1e-12) and np.array_equal(r.tau_cmd, tau) and np.array_equal(r.qd, qd)
        assert np.allclose(r.t_device, t - 3e-4 + 100.0, rtol=0.0, atol=1e-9)
        assert r.meta["note"] == "unit test" and not r.meta["truncated"] and r.meta["run_end"]["reason"] == "completed"
        assert r.sha256 and r.source == str(path)
    raw = read_mcap_raw(path)
    schemas = {s.name: json.loads(s.data) for s in raw["schemas"].values()}
    assert set(schemas) == {"ballbot.MotorCommand", "ballbot.MotorState", "ballbot.CanFrame", "ballbot.Event"}
    assert all(s.encoding == "jsonschema" for s in raw["schemas"].values())
    assert {c.topic for c in raw["channels"].values()} >= {"/motor/1/command", "/motor/2/state", "/can/raw", "/events"}
    again = read_mcap(path, from_raw=True)
    assert all(np.array_equal(a.qd, b.qd) and np.array_equal(a.tau_cmd, b.tau_cmd) for a, b in zip(recs, again))
    # the standard mcap reader (summary, indexes) accepts the file too
    from mcap.reader import make_reader

    with open(path, "rb") as f:
        summary = make_reader(f).get_summary()
    assert summary.statistics.message_count == 2000 * 2 * 4
    assert summary.statistics.chunk_count > 10  # streamed in small chunks


def test_truncated_file_reads_up_to_the_last_complete_chunk(tmp_path):
    full = tmp_path / "full.mcap"
    _write(full, close=False)  # like a killed process: no summary, no footer
    data = full.read_bytes()
    n_full = read_mcap(full)[0].n
    for cut in (len(data) // 2, len(data) - 7, len(data) * 3 // 4 + 13):
        part = tmp_path / f"cut{cut}.mcap"
        part.write_bytes(data[:cut])
        recs = read_mcap(part)
        assert recs[0].meta["truncated"] and 0 < recs[0].n <= n_full
        assert np.all(np.diff(recs[0].t) > 0)
    tiny = tmp_path / "tiny.mcap"
    tiny.write_bytes(data[:200])  # header + metadata, no chunk yet
    with pytest.raises(RecordingError, match="truncated") as info:
        read_mcap(tiny)
    assert "\n" not in str(info.value)


def test_corrupt_and_foreign_files(tmp_path):
    path = tmp_path / "c.mcap"
    _write(path)
    from mcap.reader import make_reader

    with open(path, "rb") as f:
        chunk = make_reader(f).get_summary().chunk_indexes[3]
    data = bytearray(path.read_bytes())
    data[chunk.chunk_start_offset + chunk.chunk_length // 2] ^= 0xFF  # inside a chunk's payload
    bad = tmp_path / "bad.mcap"
    bad.write_bytes(bytes(data))
    with pytest.raises(RecordingError, match="corrupt"):
        read_mcap(bad)
    text = tmp_path / "text.mcap"
    text.write_text("t,tau_cmd,q,qd\n0,0,0,0\n")
    with pytest.raises(RecordingError, match="not an MCAP"):
        read_mcap(text)
    empty = tmp_path / "empty.mcap"
    empty.write_bytes(b"")
    with pytest.raises(RecordingError, match="empty"):
        read_mcap(empty)
    with pytest.raises(RecordingError, match="no such file"):
        load_recordings(tmp_path / "missing.mcap")


def test_mcap_without_motor_channels(tmp_path):
    from mcap.writer import Writer

    path = tmp_path / "other.mcap"
    with open(path, "wb") as f:
        w = Writer(f)
        w.start()
        w.add_metadata("ballbot.recording", {"motor_model": json.dumps("rs05")})
        sid = w.register_schema("x", "jsonschema", b"{}")
        ch = w.register_channel("/imu", "json", sid)
        w.add_message(ch, 1, b"{}", 1)
        w.finish()
    with pytest.raises(RecordingError, match="no motor state channels"):
        read_mcap(path)


@pytest.mark.parametrize("content", [b"", b"garbage" * 50, None])
def test_fit_cli_on_bad_mcap_is_one_line(tmp_path, capsys, content):
    path = tmp_path / "x.mcap"
    if content is not None:
        path.write_bytes(content)
    rc = main(["fit", str(path)])
    err = capsys.readouterr().err
    assert rc == 2 and len(err.strip().splitlines()) == 1 and "Traceback" not in err and str(path) in err


def test_log_cli_unknown_interface_in_a_subprocess(tmp_path):
    argv = ["log", "--interface", "kvaser", "--motors", "1", "--out", str(tmp_path / "a.mcap")]
    proc = subprocess.run([sys.executable, "-m", "ballbot.cli", *argv], capture_output=True, text=True, timeout=60)
    assert proc.returncode == 2 and "invalid choice" in proc.stderr
    assert len(proc.stderr.strip().splitlines()) == 1 and "Traceback" not in proc.stderr


def test_log_cli_bad_input_one_line_errors(tmp_path, capsys):
    cases = [
        (["log", "--motors", "1,,x", "--out", str(tmp_path / "a.mcap")], "bad motor list"),
        (["log", "--motors", "0", "--out", str(tmp_path / "a.mcap")], "out of range"),
        (
            [
                "log",
                "--interface",
                "socketcan",
                "--channel",
                "can0",
                "--motors",
                "1",
                "--out",
                str(tmp_path / "a.mcap"),
            ],
            "--i-understand-motors-will-move",
        ),
        (["log", "--motors", "1"], "--out"),
        (["log", "--motors", "1", "--peak", "2", "--out", str(tmp_path / "a.mcap")], "max-torque"),
        (["log", "--motors", "1", "--emulate-fault", "melt@1", "--out", str(tmp_path / "a.mcap")], "fault"),
        (["log", "--motors", "1", "--script", "spin", "--out", str(tmp_path / "a.mcap")], "--experiment balance"),
        (["log", "--motors", "1", "--out", str(tmp_path / "d.mcap")], "is a directory"),
        (["log", "--motors", "1", "--emulate-fault", "encoder@3/7", "--out", str(tmp_path / "b.mcap")], "motor(s) 7"),
        (["log", "--motors", "1", "--emulate-fault", "overtemp@3:75", "--out", str(tmp_path / "b.mcap")], "no VALUE"),
        (["log", "--motors", "1", "--emulate-fault", "drop@1:0", "--out", str(tmp_path / "b.mcap")], "does nothing"),
        (["log", "--motors", "1", "--emulate-fault", "overtemp@1000", "--out", str(tmp_path / "b.mcap")], "ends at"),
    ]
    (tmp_path / "d.mcap").mkdir()
    for argv, word in cases:
        rc = main(argv)
        err = capsys.readouterr().err
        assert rc == 2, (argv, err)
        assert len(err.strip().splitlines()) == 1 and "Traceback" not in err, err
        assert word in err, (word, err)


def test_dry_run_prints_the_plan_and_sends_nothing(tmp_path, capsys):
    rc = main(["log", "--motors", "1,2", "--experiment", "chirp", "--amplitude", "0.1", "--duration", "2", "--dry-run"])
    out = capsys.readouterr().out
    assert rc == 0 and "chirp" in out and "dry run: no frames sent" in out and "motors 1,2" in out
    assert not list(tmp_path.iterdir())
