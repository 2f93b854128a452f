"""``--report OUT.html`` on ``ballbot fit`` and ``ballbot diagnose``: onto a directory, into a missing folder, or
onto an input or another output is one line and exit 2 before any work (the recording is never read)."""

from __future__ import annotations

from pathlib import Path

import pytest

from ballbot.cli import main

ROOT = Path(__file__).resolve().parents[2]
CSV = ROOT / "data" / "recordings" / "ramp_synthetic_a.csv"
SERVO = sorted((ROOT / "data" / "recordings" / "bam_xl330").glob("*.json.gz"))[0]


def _refused(argv: list[str], capsys) -> str:
    rc = main(argv)
    err = capsys.readouterr().err.strip()
    assert rc == 2 and len(err.splitlines()) == 1 and "--report" in err, (rc, err)
    return err


@pytest.mark.parametrize(
    "command, inputs",
    [("fit", [str(CSV)]), ("diagnose", [str(CSV)]), ("diagnose", [str(SERVO)]), ("diagnose", ["--robot", "none.mcap"])],
    ids=["fit", "diagnose-motor", "diagnose-servo", "diagnose-robot"],
)
def test_report_onto_a_directory_or_into_a_missing_folder_is_refused(command, inputs, tmp_path, capsys):
    assert "is a directory" in _refused([command, *inputs, "--report", str(tmp_path)], capsys)
    missing = tmp_path / "no" / "such" / "r.html"
    assert "does not exist" in _refused([command, *inputs, "--report", str(missing)], capsys)
    assert not (tmp_path / "no").exists()


def test_report_onto_the_json_or_the_recording_is_refused(tmp_path, capsys):
    out = tmp_path / "r.html"
    assert "is also --json" in _refused(["fit", str(CSV), "--json", str(out), "--report", str(out)], capsys)
    assert "input recording" in _refused(["diagnose", str(CSV), "--report", str(CSV)], capsys)
    assert not out.exists() and CSV.stat().st_size > 0
