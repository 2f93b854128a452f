"""Import of foreign python-can logs (.asc, .blf, .log, .trc) holding RobStride frames."""

from __future__ import annotations

import can
import numpy as np
import pytest

from sysid.experiment.profiles import RampExperiment
from sysid.experiment.runner import run_emulated
from sysid.recording.load import load_recordings
from sysid.recording.mcap_file import read_mcap
from sysid.recording.mcap_io import read_mcap_raw
from tribology.errors import RecordingError


@pytest.fixture(scope="module")
def logged(tmp_path_factory):
    path = tmp_path_factory.mktemp("imp") / "src.mcap"
    run_emulated(path, motors=[1, 2], experiment=RampExperiment(rate=1.0, peak=0.2, rest=0.2, lead=0.1))
    return path


# worst |period difference| to the MCAP measured per format (2026-12-25): 1.06e-6, 2.3e-7, 1.15e-6, 1.15e-6 s (the
# formats keep about 1 us); tolerances 3.8-4.3x
PERIOD_TOL = {".asc": 4e-6, ".blf": 1e-6, ".log": 4.5e-6, ".trc": 4.5e-6}


@pytest.mark.parametrize("suffix", [".asc", ".blf", ".log", ".trc"])
def test_python_can_logs_import_like_the_mcap(tmp_path, logged, suffix, record_property):
    frames = read_mcap_raw(logged)["messages"]["/can/raw"]
    t0 = 1_700_000_000.0
    out = tmp_path / f"capture{suffix}"
    with can.Logger(str(out)) as log:
        for f in frames:
            log(
                can.Message(
                    timestamp=t0 + f["t_host"],
                    arbitration_id=f["id"],
                    is_extended_id=True,
                    data=bytes.fromhex(f["data"]),
                    is_rx=f["dir"] == "rx",
                    channel=0,
                )
            )
    imported = load_recordings(out)
    ref = read_mcap(logged)
    assert [r.motor for r in imported] == [r.motor for r in ref] == ["1", "2"]
    for a, b in zip(imported, ref):
        assert a.n == b.n
        assert np.array_equal(a.qd, b.qd) and np.array_equal(a.tau_cmd, b.tau_cmd)
        assert np.allclose(a.q, b.q, atol=1e-9)
        dt_a, dt_b = np.diff(a.t), np.diff(b.t)
        record_property(f"period_error_{a.motor}", float(np.max(np.abs(dt_a - dt_b))))
        assert np.allclose(dt_a, dt_b, rtol=0.0, atol=PERIOD_TOL[suffix])
        assert a.meta["imported_from"] == suffix[1:] and a.sha256
        a.validate()


def test_bad_logs_are_one_line_recording_errors(tmp_path):
    junk = tmp_path / "junk.blf"
    junk.write_bytes(b"\x00\x01not a blf file" * 10)
    with pytest.raises(RecordingError) as info:
        load_recordings(junk)
    assert "\n" not in str(info.value)
    other = tmp_path / "other.asc"
    with can.Logger(str(other)) as log:
        for i in range(20):
            log(can.Message(timestamp=i * 0.01, arbitration_id=0x123, is_extended_id=False, data=bytes(8)))
    with pytest.raises(RecordingError, match="no 29-bit"):
        load_recordings(other)
    ext = tmp_path / "ext.asc"
    with can.Logger(str(ext)) as log:
        for i in range(20):
            log(can.Message(timestamp=i * 0.01, arbitration_id=0x18FF0001, is_extended_id=True, data=bytes(8)))
    with pytest.raises(RecordingError, match="no RobStride"):
        load_recordings(ext)
