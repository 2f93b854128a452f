"""Every bad recording ends in one line on stderr and a non-zero exit, never a traceback."""

from __future__ import annotations

import re

import numpy as np
import pytest

from ballbot.cli import main
from sysid.experiment.profiles import RampExperiment
from sysid.experiment.synthetic import synthetic_recording
from sysid.recording.base import Recording
from sysid.recording.csv_file import write_csv
from tribology import SensorSpec


def run_fit(capsys, *paths) -> tuple[int, str, str]:
    code = main(["fit", *map(str, paths)])
    out, err = capsys.readouterr()
    return code, out, err


def assert_one_line_error(code: int, err: str, *needles: str) -> None:
    assert code == 2, (code, err)  # bad input; a crash would be exit 1 with "internal error"
    assert "internal error" not in err
    lines = [ln for ln in err.strip().splitlines() if "warning" not in ln]
    assert len(lines) == 1, err
    assert "Traceback" not in err
    message = re.sub(r"\S*pytest-of-\S*", "PATH", lines[0])  # the tmp path must not match a needle
    for n in needles:
        assert n in message, message


@pytest.fixture()
def good(ramp_recording) -> Recording:
    return ramp_recording.slice(0, ramp_recording.n)


def write(tmp_path, rec, name="rec.csv"):
    return write_csv(tmp_path / name, rec)


def test_missing_file(capsys, tmp_path):
    code, _, err = run_fit(capsys, tmp_path / "nope.csv")
    assert_one_line_error(code, err, "no such file")


def test_missing_column(capsys, tmp_path, good):
    path = write(tmp_path, good)
    text = path.read_text().replace("t,tau_cmd,q,qd", "time,tau_cmd,q,qd")
    path.write_text(text)
    code, _, err = run_fit(capsys, path)
    assert_one_line_error(code, err, "missing column", "t")


def test_nan_value(capsys, tmp_path, good):
    good.qd[100] = np.nan
    code, _, err = run_fit(capsys, write(tmp_path, good))
    assert_one_line_error(code, err, "qd", "NaN", "sample 100")


def test_inf_value(capsys, tmp_path, good):
    good.tau_cmd[7] = np.inf
    code, _, err = run_fit(capsys, write(tmp_path, good))
    assert_one_line_error(code, err, "tau_cmd", "NaN/inf")


def test_time_backwards(capsys, tmp_path, good):
    good.t[500] = good.t[498]
    code, _, err = run_fit(capsys, write(tmp_path, good))
    assert_one_line_error(code, err, "backwards")


def test_duplicate_time(capsys, tmp_path, good):
    good.t[500] = good.t[499]
    code, _, err = run_fit(capsys, write(tmp_path, good))
    assert_one_line_error(code, err, "duplicate time")


def test_too_few_samples(capsys, tmp_path, good):
    code, _, err = run_fit(capsys, write(tmp_path, good.slice(0, 30)))
    assert_one_line_error(code, err, "samples")


def test_never_breaks_away(capsys, tmp_path):
    rec = synthetic_recording({"J": 6e-4, "Dc": 0.1, "Dv": 0.005}, RampExperiment(rate=0.05, peak=0.08), seed=1)
    code, _, err = run_fit(capsys, write(tmp_path, rec))
    assert_one_line_error(code, err, "never broke away", "--peak")


def test_position_in_degrees(capsys, tmp_path, good):
    good.q = np.degrees(good.q)
    code, _, err = run_fit(capsys, write(tmp_path, good))
    assert_one_line_error(code, err, "degrees")


def test_velocity_in_degrees(capsys, tmp_path, good):
    good.qd = np.degrees(good.qd)
    good.meta["qd_range"] = 5000.0
    code, _, err = run_fit(capsys, write(tmp_path, good))
    assert_one_line_error(code, err, "deg/s")


def test_time_in_milliseconds(capsys, tmp_path, good):
    good.t = good.t * 1000.0
    code, _, err = run_fit(capsys, write(tmp_path, good))
    assert_one_line_error(code, err, "ms")


def test_torque_in_millinewton_metres(capsys, tmp_path, good):
    good.tau_cmd = good.tau_cmd * 1000.0
    code, _, err = run_fit(capsys, write(tmp_path, good))
    assert_one_line_error(code, err, "mN m")


def test_empty_file(capsys, tmp_path):
    path = tmp_path / "empty.csv"
    path.write_text("")
    code, _, err = run_fit(capsys, path)
    assert_one_line_error(code, err, "empty")


def test_header_only(capsys, tmp_path):
    path = tmp_path / "header.csv"
    path.write_text("t,tau_cmd,q,qd\n")
    code, _, err = run_fit(capsys, path)
    assert_one_line_error(code, err, "no samples")


def test_truncated_file(capsys, tmp_path, good):
    path = write(tmp_path, good)
    data = path.read_bytes()
    path.write_bytes(data[: len(data) - 25])  # cut in the middle of the last row
    code, _, err = run_fit(capsys, path)
    assert_one_line_error(code, err, "truncated")


def test_non_numeric_cell(capsys, tmp_path, good):
    path = write(tmp_path, good)
    lines = path.read_text().splitlines()
    i = next(k for k, ln in enumerate(lines) if not ln.startswith("#")) + 5
    cells = lines[i].split(",")
    cells[2] = "abc"
    lines[i] = ",".join(cells)
    path.write_text("\n".join(lines) + "\n")
    code, _, err = run_fit(capsys, path)
    assert_one_line_error(code, err, "not a number", "column q")


def test_unknown_suffix(capsys, tmp_path):
    path = tmp_path / "rec.txt"
    path.write_text("x")
    code, _, err = run_fit(capsys, path)
    assert_one_line_error(code, err, "unknown recording type")


def test_bad_option_is_one_line(capsys):
    code = None
    with pytest.raises(SystemExit) as exc:
        main(["fit", "--holdout"])
    code = exc.value.code
    err = capsys.readouterr().err
    assert code == 2 and len(err.strip().splitlines()) == 1


def test_saturated_velocity_warns_and_still_fits(capsys, tmp_path):
    # Dv small and a high peak: the wheel exceeds the 50 rad/s full scale.
    rec = synthetic_recording(
        {"J": 6e-4, "Dc": 0.1, "Dv": 0.002},
        RampExperiment(rate=0.1, peak=0.25),
        seed=2,
        sensor=SensorSpec(qd_noise=0.02),
    )
    assert np.max(np.abs(rec.qd)) >= 49.9
    code, out, err = run_fit(capsys, write(tmp_path, rec))
    assert code == 0
    assert "saturated" in err and "warning" in err
    assert "Dc" in out


def test_saturated_torque_warns(tmp_path, good):
    good.tau_cmd[:5] = 5.5
    warnings = good.validate()
    assert any("tau_cmd" in w and "saturated" in w for w in warnings)


def test_a_column_named_twice(capsys, tmp_path, good):
    """Found by the reader property test: 'qd ' and 'qd' are one column once the names are stripped."""
    path = write(tmp_path, good)
    path.write_text(path.read_text().replace("t,tau_cmd,q,qd", "t,tau_cmd,q,qd ").replace(",temp_c", ",qd", 1))
    lines = path.read_text().splitlines()
    header = next(ln for ln in lines if not ln.startswith("#"))
    assert header.count("qd") == 2, header
    code, _, err = run_fit(capsys, path)
    assert_one_line_error(code, err, "qd", "more than once")
