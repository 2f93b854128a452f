"""Property test of the BAM JSON servo reader: any mutated log ends in a recording or a BallbotError, in time.

Mutations: a metadata or entry value replaced by any JSON value, a key dropped or renamed, a container replaced
by another type, the file cut at any byte (plain and gzip). Every outcome is either recordings that pass the units
sanity layer or one-line :class:`~tribology.errors.BallbotError`; no other exception, each example within a
deadline.
"""

from __future__ import annotations

import copy
import gzip
import json
import time

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from sysid.experiment.servo import emulated_servo_log
from sysid.recording.bam_json import bam_log
from sysid.recording.load import load_recordings
from tribology.errors import BallbotError

N_ENTRIES = 260  # over the 200-sample minimum, small enough for many examples
DEADLINE_S = 2.0  # per example: read plus validate
JSON_VALUES = st.recursive(
    st.one_of(
        st.none(),
        st.booleans(),
        st.integers(-(10**20), 10**20),
        st.floats(allow_nan=True, allow_infinity=True),
        st.text(max_size=5),
    ),
    lambda inner: st.lists(inner, max_size=3) | st.dictionaries(st.text(max_size=3), inner, max_size=3),
    max_leaves=6,
)


@pytest.fixture(scope="module")
def bam():
    log = bam_log(*emulated_servo_log("mx64", 32, "lift_and_drop"))
    log["entries"] = log["entries"][:N_ENTRIES]
    return log


def _target(log: dict, data) -> tuple[dict, str]:
    """(the object to mutate, its key): the log's metadata or one entry."""
    if data.draw(st.booleans(), label="metadata"):
        return log, data.draw(st.sampled_from(sorted(log)), label="key")
    k = data.draw(st.integers(0, N_ENTRIES - 1), label="entry")
    return log["entries"][k], data.draw(st.sampled_from(sorted(log["entries"][0])), label="key")


def _mutated(bam: dict, data) -> dict:
    log = copy.deepcopy(bam)
    obj, key = _target(log, data)
    how = data.draw(st.sampled_from(["value", "drop", "rename", "type"]), label="mutation")
    if how == "value":
        obj[key] = data.draw(JSON_VALUES, label="value")
    elif how == "drop":
        obj.pop(key)
    elif how == "rename":
        obj[data.draw(st.text(max_size=8), label="new key")] = obj.pop(key)
    else:  # a container of another type: the entries, one entry, or the whole log
        which = data.draw(st.sampled_from(["entries", "entry", "log"]), label="container")
        other = data.draw(st.sampled_from([[], {}, "x", 0, None, [[]]]), label="replacement")
        if which == "entries":
            log["entries"] = other
        elif which == "entry":
            log["entries"][data.draw(st.integers(0, N_ENTRIES - 1))] = other
        else:
            return other  # type: ignore[return-value]
    return log


def _reads_or_refuses(path) -> None:
    t0 = time.perf_counter()
    try:
        for rec in load_recordings(path):
            rec.validate()
    except BallbotError as exc:
        assert "\n" not in str(exc), str(exc)
    assert time.perf_counter() - t0 < DEADLINE_S


SETTINGS = settings(
    max_examples=150, deadline=None, derandomize=True, suppress_health_check=[HealthCheck.function_scoped_fixture]
)


@SETTINGS
@given(data=st.data())
def test_a_mutated_log_reads_or_refuses(tmp_path, bam, data):
    path = tmp_path / "fuzz.json"
    path.write_text(json.dumps(_mutated(bam, data)))
    _reads_or_refuses(path)


@SETTINGS
@given(data=st.data(), gz=st.booleans())
def test_a_truncated_log_reads_or_refuses(tmp_path, bam, data, gz):
    raw = json.dumps(bam).encode()
    if gz:
        raw = gzip.compress(raw)
    cut = data.draw(st.integers(0, len(raw)), label="cut")
    path = tmp_path / ("fuzz.json.gz" if gz else "fuzz.json")
    path.write_bytes(raw[:cut])
    _reads_or_refuses(path)
