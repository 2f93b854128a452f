"""Servo logs in the wrong units: one line naming the column and the likely unit, exit 2, for fit and diagnose."""

from __future__ import annotations

import copy
import json
import math
import re

import numpy as np
import pytest

from ballbot.cli import main
from sysid.diagnosis.servo import diagnose_servo
from sysid.experiment.servo import emulated_servo_log
from sysid.fit.servo import family_warnings
from sysid.recording.bam_json import bam_log
from sysid.recording.load import load_recordings
from sysid.recording.sanity import travel_ratio


@pytest.fixture(scope="module")
def bam():
    """An emulated MX-64 lift-and-drop run as a BAM JSON object (positions in rad, speed in rad/s)."""
    return bam_log(*emulated_servo_log("mx64", 32, "lift_and_drop"))


def _each(change):
    def apply(d):
        for e in d["entries"]:
            change(e)

    return apply


def _scale(key, factor):
    return lambda e: e.__setitem__(key, e[key] * factor)


def _positions_in_degrees_no_speed(e):
    e["position"] = math.degrees(e["position"])
    e.pop("speed")


def _degrees_and_rpm(e):
    e["position"] = math.degrees(e["position"])
    e["speed"] = e["speed"] * 60.0 / (2.0 * math.pi)


RPM = 60.0 / (2.0 * math.pi)
DEG = 180.0 / math.pi
WRONG_UNITS = {
    "speed in rpm": (_each(_scale("speed", RPM)), ["speed (qd) is 9.5", "rpm", "convert to rad/s"]),
    "goals in degrees": (_each(_scale("goal_position", DEG)), ["goal_position spans 90", "(58x)", "degrees"]),
    "positions and speed in degrees": (
        _each(lambda e: (_scale("position", DEG)(e), _scale("speed", DEG)(e))),
        ["position (q) swings 153.8 rad on a pendulum", "degrees"],
    ),
    "positions in degrees, no speed": (_each(_positions_in_degrees_no_speed), ["position (q) swings", "degrees"]),
    "positions in degrees, speed in rpm": (_each(_degrees_and_rpm), ["positions in degrees with speed in rpm"]),
    "positions in degrees only": (_each(_scale("position", DEG)), ["q looks like degrees"]),  # the motor check
}


def _refusal(capsys, argv) -> str:
    code = main(argv)
    err = capsys.readouterr().err
    lines = [ln for ln in err.strip().splitlines() if "warning" not in ln]
    assert code == 2, err
    assert len(lines) == 1 and "Traceback" not in err and "internal error" not in err, err
    return re.sub(r"\S*pytest-of-\S*", "PATH", lines[0])


@pytest.mark.parametrize("command", ["fit", "diagnose"])
@pytest.mark.parametrize("case", list(WRONG_UNITS))
def test_wrong_units_are_one_line_and_exit_2(capsys, tmp_path, bam, case, command):
    """fit and diagnose run the same units layer before any work: the same line for both."""
    change, needles = WRONG_UNITS[case]
    log = copy.deepcopy(bam)
    change(log)
    path = tmp_path / "bad.json"
    path.write_text(json.dumps(log))
    message = _refusal(capsys, [command, str(path)])
    for needle in needles:
        assert needle in message, message


def test_the_clean_log_passes_the_servo_checks(tmp_path, bam, record_property):
    path = tmp_path / "ok.json"
    path.write_text(json.dumps(bam))
    rec = load_recordings(path)[0]
    assert rec.validate() == []
    record_property("travel_ratio_error", abs(travel_ratio(rec.t, rec.q, rec.qd) - 1.0))
    assert travel_ratio(rec.t, rec.q, rec.qd) == pytest.approx(1.0, abs=0.01)  # measured 2.4e-3 (2026-12-25); 4.1x
    assert np.ptp(rec.q) < 2.0 * math.pi


def test_family_warnings_name_an_implausible_motor():
    assert family_warnings({"kt": 1.6, "R": 2.0}, "mx64", 15.0) == []  # the family's nominal
    assert family_warnings({"kt": 1.6 * 2.5, "R": 2.0 * 2.5}, "mx64", 15.0) == []  # within 3x either way
    assert family_warnings({"kt": 1e3, "R": 1e-3}, "xl320", 7.5) == []  # no nominal values for the xl320
    out = family_warnings({"kt": 2.15, "R": 0.010}, "mx64", 15.0)  # what speed in rpm fitted to
    assert len(out) == 2
    assert "stall torque kt*vin/R = 3225 N m" in out[0] and "269x the mx64's nominal 12 N m" in out[0]
    assert "fitted R = 0.01 ohm" in out[1] and "0.005x" in out[1]
    low = family_warnings({"kt": 1.6, "R": 7.0}, "mx64", 15.0)  # R 3.5x: stall 0.29x
    assert len(low) == 2 and "0.286x" in low[0] and "3.5x" in low[1]


def test_the_fit_warns_when_the_motor_is_implausible(capsys, tmp_path):
    """A servo whose R is a fifth of the family's: the fit finds a low R and says so in a warning line and the JSON."""
    rec, load = emulated_servo_log("mx64", 32, "lift_and_drop", motor={"R": 0.4})
    path = tmp_path / "low_r.json"
    path.write_text(json.dumps(bam_log(rec, load)))
    out = tmp_path / "fit.json"
    assert main(["fit", str(path), "--json", str(out)]) == 0
    err = capsys.readouterr().err
    report = json.loads(out.read_text())
    warned = [w for w in report["warnings"] if w.startswith("servo fit: fitted")]
    assert len(warned) == 2, report["warnings"]
    fitted_r = report["motors"]["1"]["params"]["R"]["value"]
    assert fitted_r < 2.0 / 3.0  # the fit finds the low R (the log does not pin its exact value)
    assert f"fitted R = {fitted_r:.4g} ohm" in warned[1] and "x the mx64's nominal 2 ohm" in warned[1]
    assert all(w in err for w in warned)


@pytest.mark.slow
def test_the_diagnosis_reports_its_warnings_in_the_json_and_on_note():
    """A truncated log of a servo whose R is a fifth of the family's, without a torque-off phase: the units layer's
    line, the two family lines and the free-fall note, each in ``warnings`` and given to ``note``, in that order."""
    rec, _ = emulated_servo_log("mx64", 32, "sin_sin", motor={"R": 0.4}, duration=3.0)
    rec.meta["truncated"] = True
    noted: list[str] = []
    report = diagnose_servo([rec], effects=(), note=noted.append)
    warnings = report["warnings"]
    assert warnings == noted and all(isinstance(w, str) and "\n" not in w for w in warnings)
    assert "truncated recording" in warnings[0]
    family = [w for w in warnings if w.startswith("servo diagnosis baseline: fitted")]
    assert len(family) == 2 and "x the mx64's nominal 2 ohm" in family[1], warnings
    fitted_r = report["baseline"]["params"]["R"]
    assert fitted_r < 2.0 / 3.0 and f"fitted R = {fitted_r:.4g} ohm" in family[1]
    assert warnings[-1] == report["notes"][0] and "no torque-off phase" in warnings[-1]
    assert len(warnings) == 4
