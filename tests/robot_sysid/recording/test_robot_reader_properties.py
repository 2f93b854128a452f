"""Property tests of the robot recording readers and the column map: any input made from a valid file (mutated
bytes, lines, cells, columns, message values, map entries) ends in a recording or a one-line ``BallbotError``,
never another exception and never a numpy warning (overflow, invalid value), within a time bound per example.

The mutations are those of the motor readers' property tests (tests/sysid/recording/test_fuzz_readers.py).
Examples per test: ``BALLBOT_FUZZ_EXAMPLES`` (default 40 here, about 15 s in all on one core).
"""

from __future__ import annotations

import json
import os
import warnings
from pathlib import Path

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from robot_sysid.recording.columns import ColumnMap
from robot_sysid.recording.csv_file import read_robot_csv, write_robot_csv
from robot_sysid.recording.mcap_file import (
    ROBOT_METADATA,
    ROBOT_SCHEMA,
    ROBOT_STEP_SCHEMA,
    ROBOT_TOPIC,
    read_robot_mcap,
    write_robot_mcap,
)
from robot_sysid.recording.recording import columns_of
from sysid.recording.mcap_io import JsonMcapWriter
from tests.robot_sysid.recording.test_robot_recording import make_robot
from tests.sysid.recording.test_fuzz_readers import BYTE_OPS, TEXT_OPS, bounded, mutate_bytes, mutate_text
from tribology.errors import BallbotError

EXAMPLES = int(os.environ.get("BALLBOT_FUZZ_EXAMPLES", "40"))
PROPS = settings(
    max_examples=EXAMPLES,
    deadline=3000,  # ms per example: a read of a 250-sample recording takes ~20 ms
    suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large, HealthCheck.function_scoped_fixture],
    derandomize=os.environ.get("BALLBOT_FUZZ_RANDOM") is None,  # reproducible in CI
)
N = 250


def outcome(read, *args) -> str:
    """'ok' for a recording, 'error' for a one-line BallbotError; any other exception or a warning fails."""
    with bounded(10), warnings.catch_warnings():
        warnings.simplefilter("error")  # numpy overflow / invalid value, pandas dropping cells
        try:
            rec = read(*args)
        except BallbotError as exc:
            assert str(exc).strip() and "\n" not in str(exc), repr(str(exc))
            return "error"
    assert rec.n >= 200 and np.all(np.isfinite(rec.q)) and np.all(np.isfinite(rec.gyro))
    np.testing.assert_allclose(np.linalg.norm(rec.quat, axis=1), 1.0, atol=1e-9)
    return "ok"


@pytest.fixture(scope="module")
def sources(tmp_path_factory) -> dict[str, Path]:
    d = tmp_path_factory.mktemp("robot_props")
    rec = make_robot(100, n=N, optional=True)
    return {"csv": write_robot_csv(rec, d / "r.csv"), "mcap": write_robot_mcap(rec, d / "r.mcap"), "dir": d}


def test_mutated_csv_text(sources):
    data, path = sources["csv"].read_bytes(), sources["dir"] / "text.csv"
    assert outcome(read_robot_csv, sources["csv"]) == "ok"

    @PROPS
    @given(st.lists(TEXT_OPS, min_size=1, max_size=4))
    def prop(ops):
        path.write_bytes(mutate_text(data, ops))
        outcome(read_robot_csv, path)

    prop()


@pytest.mark.parametrize("kind", ["csv", "mcap"])
def test_mutated_bytes(sources, kind):
    data, path = sources[kind].read_bytes(), sources["dir"] / f"bytes.{kind}"
    read = read_robot_csv if kind == "csv" else read_robot_mcap
    assert outcome(read, sources[kind]) == "ok"

    @PROPS
    @given(st.lists(BYTE_OPS, min_size=1, max_size=3))
    def prop(ops):
        path.write_bytes(mutate_bytes(data, ops))
        outcome(read, path)

    prop()


VALUES = st.one_of(
    st.floats(allow_nan=True, allow_infinity=True),
    st.sampled_from([0.0, 1e308, -1e308, 1e-308, 5e-324, 57.29577951308232, 1000.0]),
)


@given(
    st.lists(st.tuples(st.integers(0, 10**6), st.integers(0, N - 1), VALUES), min_size=1, max_size=6),
    st.sampled_from([None, "zero", "scale"]),
)
@PROPS
def test_mutated_csv_values(sources, cells, group):
    """Cells set to any float (NaN, inf, extremes, denormals), a whole column zeroed or scaled."""
    cols = {k: v.copy() for k, v in columns_of(read_robot_csv(sources["csv"])).items()}
    names = list(cols)
    for c, k, value in cells:
        cols[names[c % len(names)]][k] = value
    if group:
        name = names[cells[0][0] % len(names)]
        with np.errstate(all="ignore"):  # the input may overflow; the reader may not
            cols[name] = cols[name] * (0.0 if group == "zero" else cells[0][2])
    path = sources["dir"] / "values.csv"
    with open(path, "w") as f:
        f.write(",".join(names) + "\n")
        for row in np.stack([cols[c] for c in names], axis=1):
            f.write(",".join(repr(float(v)) for v in row) + "\n")
    outcome(read_robot_csv, path)


JSON = st.recursive(
    st.one_of(  # JSON has no NaN/inf (the MCAP writer refuses them; a null is the recorder's non-finite value)
        st.none(),
        st.booleans(),
        st.floats(allow_nan=False, allow_infinity=False),
        st.integers(-(2**70), 2**70),
        st.text(max_size=6),
    ),
    lambda inner: st.one_of(st.lists(inner, max_size=5), st.dictionaries(st.text(max_size=6), inner, max_size=4)),
    max_leaves=12,
)
STEP_KEYS = st.sampled_from(["t", "tau_cmd", "q", "qd", "gyro", "quat", "rpy", "acc", "tau_meas", "arms", "xy"])


@given(st.lists(st.tuples(st.integers(0, N - 1), STEP_KEYS, st.one_of(JSON, st.just("drop"))), min_size=1, max_size=5))
@PROPS
def test_mutated_mcap_messages(sources, edits):
    """Step messages with a key dropped or its value replaced by any JSON (strings, nesting, wrong lengths)."""
    rec = make_robot(100, n=N, optional=True)
    steps = [
        {
            "t": float(rec.t[k]),
            "tau_cmd": rec.tau_cmd[k].tolist(),
            "q": rec.q[k].tolist(),
            "qd": rec.qd[k].tolist(),
            "gyro": rec.gyro[k].tolist(),
            "quat": rec.quat[k].tolist(),
            "acc": rec.acc[k].tolist(),
            "arms": {j: float(a[k]) for j, a in rec.arms.items()},
        }
        for k in range(N)
    ]
    for k, key, value in edits:
        if value == "drop":
            steps[k].pop(key, None)
        else:
            steps[k][key] = value
    path = sources["dir"] / "messages.mcap"
    w = JsonMcapWriter(path, 32 * 1024, float("inf"), 0)
    w.add_metadata(ROBOT_METADATA, {"robot": "property test"})
    channel = w.json_channel(ROBOT_TOPIC, w.json_schema(ROBOT_SCHEMA, ROBOT_STEP_SCHEMA))
    for k, m in enumerate(steps):
        w.write(channel, k * 5_000_000, m)
    w.finish("ballbot.robot_run_end", {"status": "complete", "steps": N})
    outcome(read_robot_mcap, path)


FIELDS = st.sampled_from(
    ["t", "q_0", "q_1", "qd_0", "tau_cmd_2", "gyro_x", "quat_w", "quat_z", "roll", "acc_y", "arm_neck", "x", "bogus"]
)
SPECS = st.one_of(
    st.sampled_from(["t", "q_0", "q_1", "qd_2", "gyro_z", "quat_x", "missing"]),
    st.fixed_dictionaries(
        {"column": st.sampled_from(["t", "q_0", "q_2", "gyro_y", "quat_w", "tau_cmd_1"])},
        optional={
            "scale": st.one_of(st.floats(), st.integers(-(10**15), 10**15), st.text(max_size=3)),
            "sign": st.one_of(st.sampled_from([1, -1, 0, 2, True]), st.floats()),
            "offset": st.one_of(st.floats(), st.just("x")),
        },
    ),
    JSON,
)


@given(st.dictionaries(FIELDS, SPECS, max_size=5), st.one_of(st.none(), JSON))
@PROPS
def test_any_column_map(sources, fields, extra):
    """Any map (entries of any JSON) on a valid CSV and MCAP: a recording or a one-line error."""
    data = {"fields": fields} if extra is None else {"fields": fields, "meta": extra}
    try:
        cmap = ColumnMap.from_dict(json.loads(json.dumps(data)))
    except BallbotError as exc:
        assert "\n" not in str(exc)
        return
    for path, read in ((sources["csv"], read_robot_csv), (sources["mcap"], read_robot_mcap)):
        outcome(read, path, cmap)


@given(JSON)
@PROPS
def test_any_json_is_a_map_or_a_one_line_error(data):
    try:
        ColumnMap.from_dict(data)
    except BallbotError as exc:
        assert "\n" not in str(exc)
