"""Property tests of the readers: a mutated valid file never raises an uncaught exception and never hangs; it
gives a one-line error or recordings that pass the units sanity layer.

Examples per reader: ``BALLBOT_FUZZ_EXAMPLES`` (default 200); ``python scripts/fuzz_readers.py`` runs long.
"""

from __future__ import annotations

import faulthandler
import json
import math
import os
import signal
import sys
import tempfile
from contextlib import contextmanager
from pathlib import Path

import can
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from ballbot.cli import main
from sysid.experiment.profiles import RampExperiment
from sysid.experiment.runner import run_emulated
from sysid.experiment.synthetic import synthetic_recording
from sysid.fit.report import read_report
from sysid.recording.csv_file import write_csv
from sysid.recording.load import load_recordings
from sysid.recording.mcap_io import read_mcap_raw
from tribology.errors import BallbotError

EXAMPLES = int(os.environ.get("BALLBOT_FUZZ_EXAMPLES", "200"))
FUZZ = settings(
    max_examples=EXAMPLES,
    deadline=None,  # each call is bounded by an alarm instead (a hang fails, a slow example does not)
    suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large],
    derandomize=os.environ.get("BALLBOT_FUZZ_RANDOM") is None,  # reproducible in CI
)
CALL_LIMIT_S = 20


@contextmanager
def bounded(seconds: int = CALL_LIMIT_S):
    """Fail a call that does not return in ``seconds``: SIGALRM for Python code, and a faulthandler watchdog
    (twice as long) that dumps the stacks and ends the run for a hang inside C code (LAPACK, parsers)."""

    def hang(signum, frame):
        raise AssertionError(f"reader did not return within {seconds} s (a hang)")

    old = signal.signal(signal.SIGALRM, hang)
    signal.alarm(seconds)
    faulthandler.dump_traceback_later(2 * seconds, exit=True, file=sys.__stderr__)
    try:
        yield
    finally:
        faulthandler.cancel_dump_traceback_later()
        signal.alarm(0)
        signal.signal(signal.SIGALRM, old)


def check_recordings(path: Path) -> str:
    """'ok' if every recording passes the sanity layer, 'error' for a one-line error; anything else fails."""
    with bounded():
        try:
            for rec in load_recordings(path):
                rec.validate()
            return "ok"
        except BallbotError as exc:
            message = str(exc)
            assert message.strip() and "\n" not in message, repr(message)
            return "error"


@pytest.fixture(scope="module")
def sources(tmp_path_factory) -> dict[str, bytes]:
    d = tmp_path_factory.mktemp("fuzz")
    rec = synthetic_recording(
        {"J": 6e-4, "Dc": 0.1, "Dv": 0.005}, RampExperiment(rate=1.0, peak=0.2, rest=0.2, lead=0.1, cycles=1), seed=1
    )
    out = {"csv": write_csv(d / "r.csv", rec.slice(0, 600)).read_bytes()}
    mcap = d / "r.mcap"
    run_emulated(mcap, motors=[1], experiment=RampExperiment(rate=1.0, peak=0.2, rest=0.2, lead=0.05))
    out["mcap"] = mcap.read_bytes()
    frames = read_mcap_raw(mcap)["messages"]["/can/raw"]
    for suffix in ("asc", "blf"):
        path = d / f"r.{suffix}"
        with can.Logger(str(path)) as log:
            for f in frames:
                log(
                    can.Message(
                        timestamp=1.7e9 + f["t_host"],
                        arbitration_id=f["id"],
                        is_extended_id=True,
                        data=bytes.fromhex(f["data"]),
                        is_rx=f["dir"] == "rx",
                        channel=0,
                    )
                )
        out[suffix] = path.read_bytes()
    assert main(["fit", str(d / "r.csv"), "--json", str(d / "fit.json")]) == 0
    out["fit"] = (d / "fit.json").read_bytes()
    return out


CELLS = st.sampled_from(["nan", "inf", "-inf", "1e308", "-1e308", "1e20", "abc", "", "0x1F", "1,5", "NaN", "-0"])
TEXT_OPS = st.one_of(
    st.tuples(st.just("cut"), st.floats(0.0, 1.0)),
    st.tuples(st.just("cell"), st.integers(0, 10_000), st.integers(0, 8), CELLS),
    st.tuples(st.just("swap"), st.integers(0, 10_000), st.integers(0, 10_000)),
    st.tuples(st.just("dup"), st.integers(0, 10_000)),
    st.tuples(st.just("delete"), st.integers(0, 10_000)),
    st.tuples(st.just("dropcol"), st.integers(0, 8)),
    st.tuples(st.just("renamecol"), st.integers(0, 8), st.sampled_from(["time", "Q", "qd ", "", "tau"])),
    st.tuples(st.just("crlf")),
    st.tuples(st.just("encoding"), st.sampled_from(["utf-16", "latin-1", "utf-8-sig", "cp1252"])),
)
BYTE_OPS = st.one_of(
    st.tuples(st.just("cut"), st.floats(0.0, 1.0)),
    st.tuples(st.just("flip"), st.floats(0.0, 1.0), st.integers(0, 255)),
    st.tuples(st.just("dup"), st.floats(0.0, 1.0), st.integers(1, 4096)),
    st.tuples(st.just("zero"), st.floats(0.0, 1.0), st.integers(1, 4096)),
)


def mutate_text(data: bytes, ops) -> bytes:
    lines = data.decode("utf-8").split("\n")
    encoding = "utf-8"
    for op in ops:
        kind, n = op[0], len(lines)
        if kind == "cut":
            return "\n".join(lines).encode(encoding, "replace")[: int(op[1] * len(data))]
        if kind == "cell" and n:
            row = lines[op[1] % n].split(",")
            row[op[2] % len(row)] = op[3]
            lines[op[1] % n] = ",".join(row)
        elif kind == "swap" and n:
            i, j = op[1] % n, op[2] % n
            lines[i], lines[j] = lines[j], lines[i]
        elif kind == "dup" and n:
            lines.insert(op[1] % n, lines[op[1] % n])
        elif kind == "delete" and n:
            del lines[op[1] % n]
        elif kind in ("dropcol", "renamecol"):
            for k, line in enumerate(lines):
                if line and not line.startswith("#"):
                    cells = line.split(",")
                    c = op[1] % len(cells)
                    if kind == "dropcol":
                        del cells[c]
                    elif k == next(i for i, ln in enumerate(lines) if ln and not ln.startswith("#")):
                        cells[c] = op[2]
                    lines[k] = ",".join(cells)
        elif kind == "crlf":
            lines = [ln + "\r" for ln in lines]
        elif kind == "encoding":
            encoding = op[1]
    return "\n".join(lines).encode(encoding, "replace")


def mutate_bytes(data: bytes, ops) -> bytes:
    b = bytearray(data)
    for op in ops:
        pos = int(op[1] * max(len(b) - 1, 0))
        if op[0] == "cut":
            del b[pos:]
        elif op[0] == "flip" and b:
            b[pos] = op[2]
        elif op[0] == "dup":
            b[pos:pos] = b[pos : pos + op[2]]
        elif op[0] == "zero":
            b[pos : pos + op[2]] = bytes(len(b[pos : pos + op[2]]))
    return bytes(b)


def _write(data: bytes, suffix: str) -> Path:
    fd, name = tempfile.mkstemp(suffix=suffix)
    with os.fdopen(fd, "wb") as f:
        f.write(data)
    return Path(name)


@pytest.mark.parametrize("kind, suffix", [("csv", ".csv"), ("asc", ".asc")])
def test_mutated_text_recordings(sources, kind, suffix):
    assert check_recordings(_write(sources[kind], suffix)) == "ok"  # the unmutated file is valid

    @FUZZ
    @given(st.lists(TEXT_OPS, min_size=1, max_size=4))
    def prop(ops):
        path = _write(mutate_text(sources[kind], ops), suffix)
        try:
            check_recordings(path)
        finally:
            path.unlink()

    prop()


@pytest.mark.parametrize("kind, suffix", [("mcap", ".mcap"), ("blf", ".blf"), ("csv", ".csv")])
def test_mutated_binary_recordings(sources, kind, suffix):
    assert check_recordings(_write(sources[kind], suffix)) == "ok"

    @FUZZ
    @given(st.lists(BYTE_OPS, min_size=1, max_size=3))
    def prop(ops):
        path = _write(mutate_bytes(sources[kind], ops), suffix)
        try:
            check_recordings(path)
        finally:
            path.unlink()

    prop()


JSON_VALUES = st.sampled_from([None, math.nan, math.inf, -1.0, 1e308, "abc", [], {}, True, 0])


def _paths(obj, prefix=()):
    if isinstance(obj, dict):
        for k, v in obj.items():
            yield (*prefix, k)
            yield from _paths(v, (*prefix, k))
    elif isinstance(obj, list):
        for i, v in enumerate(obj):
            yield (*prefix, i)
            yield from _paths(v, (*prefix, i))


def test_mutated_fit_reports(sources):
    report = json.loads(sources["fit"])
    paths = list(_paths(report))

    @FUZZ
    @given(
        st.lists(st.tuples(st.integers(0, len(paths) - 1), st.one_of(st.just("delete"), JSON_VALUES)), max_size=4),
        st.one_of(st.none(), st.floats(0.0, 1.0)),
    )
    def prop(edits, cut):
        doc = json.loads(sources["fit"])
        for index, value in edits:
            *parent, key = paths[index]
            node = doc
            try:
                for p in parent:
                    node = node[p]
                if value == "delete":
                    del node[key]
                else:
                    node[key] = value
            except (KeyError, IndexError, TypeError):
                continue  # an earlier edit removed or replaced the parent
        data = json.dumps(doc).encode()
        path = _write(data[: int(cut * len(data))] if cut is not None else data, ".json")
        try:
            with bounded():
                try:
                    checked = read_report(path)
                    for name in ("J", "Dc", "Dv"):
                        assert math.isfinite(checked["params"][name]["value"])
                except BallbotError as exc:
                    assert str(exc).strip() and "\n" not in str(exc)
        finally:
            path.unlink()

    prop()


STATE_FIELDS = ["seq", "t_host", "t_device", "motor", "q", "qd", "tau", "temp_c", "mode", "faults"]
BAD_VALUES = st.sampled_from([None, "abc", [1], {}, True, 1e308, -1.0, math.nan, 2**70, ""])


def test_mutated_mcap_messages(sources, tmp_path):
    """JSON-level mutations of the state and command messages (the byte-level test mostly hits CRC errors)."""
    from mcap.writer import Writer

    raw = read_mcap_raw(_write(sources["mcap"], ".mcap"))
    meta = raw["metadata"]

    @FUZZ
    @given(
        st.lists(
            st.tuples(
                st.sampled_from(["/motor/1/state", "/motor/1/command"]),
                st.integers(0, 10_000),
                st.sampled_from([*STATE_FIELDS, "tau_requested", "phase"]),
                st.one_of(st.just("delete"), BAD_VALUES),
            ),
            min_size=1,
            max_size=3,
        )
    )
    def prop(edits):
        messages = {t: [dict(m) for m in raw["messages"][t]] for t in ("/motor/1/state", "/motor/1/command")}
        for topic, index, field, value in edits:
            msg = messages[topic][index % len(messages[topic])]
            if value == "delete":
                msg.pop(field, None)
            else:
                msg[field] = value
        path = tmp_path / "m.mcap"
        with path.open("wb") as f:
            w = Writer(f)
            w.start()
            for name, record in meta.items():
                w.add_metadata(name, {k: json.dumps(v) for k, v in record.items()})
            sid = w.register_schema("ballbot", "jsonschema", b"{}")
            for topic, msgs in messages.items():
                ch = w.register_channel(topic, "json", sid)
                for m in msgs:
                    t = m.get("t_host")
                    finite = isinstance(t, (int, float)) and not isinstance(t, bool) and math.isfinite(t)
                    t_ns = int(1e9 * t) if finite and 0 <= t < 9e9 else 0  # MCAP's log time (not read back)
                    w.add_message(ch, t_ns, json.dumps(m).encode(), t_ns)
            w.finish()
        check_recordings(path)

    prop()


def test_mutated_csv_through_the_fit(sources, tmp_path, capsys):
    """The whole `ballbot fit` on mutated files: exit 0 (a fit), 2 (bad input) or 3 (solver), one line on error."""

    @settings(FUZZ, max_examples=max(10, EXAMPLES // 10))
    @given(st.lists(TEXT_OPS, min_size=1, max_size=2))
    def prop(ops):
        path = tmp_path / "r.csv"
        path.write_bytes(mutate_text(sources["csv"], ops))
        with bounded(60):
            rc = main(["fit", str(path)])
        err = [ln for ln in capsys.readouterr().err.splitlines() if ": warning: " not in ln]
        assert rc in (0, 2, 3), (rc, err)
        assert (rc == 0) == (err == []) and len(err) <= 1 and "internal error" not in "".join(err), err

    prop()
