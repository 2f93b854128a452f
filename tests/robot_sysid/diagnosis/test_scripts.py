"""Bad options of the robot-diagnosis research scripts: an error line and exit 2, before any twin runs."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[3]


@pytest.mark.parametrize(
    "script, argv, needle",
    [
        ("bench/bench_robot_diagnose.py", ["--script", "zigzag"], "invalid choice: 'zigzag'"),
        ("scripts/robot_diagnosis_families.py", ["--script", "zigzag"], "invalid choice: 'zigzag'"),
        ("scripts/robot_diagnosis_families.py", ["--only", "torsion,gravity"], "unknown case families gravity"),
    ],
)
def test_bad_script_options_are_refused_without_a_traceback(script, argv, needle):
    r = subprocess.run([sys.executable, str(ROOT / script), *argv], capture_output=True, text=True, timeout=120)
    assert r.returncode == 2
    last = r.stderr.strip().splitlines()[-1]
    assert needle in last and "Traceback" not in r.stderr


def test_structural_rejudge_refuses_a_file_it_did_not_write_and_an_md_over_an_input(tmp_path):
    rows, bad = tmp_path / "rows.json", tmp_path / "bad.json"
    rows.write_text((ROOT / "docs/results/structural_twins.json").read_text())
    bad.write_text("{not json")
    script = str(ROOT / "scripts/structural_twins.py")
    for argv, needle in (
        (["--json", str(rows), "--rejudge", str(bad)], "is not a file of rows this script wrote"),
        (["--json", str(bad), "--rejudge", str(rows)], "is not a file of rows this script wrote"),
        (["--json", str(rows), "--rejudge", str(bad), "--md", str(rows)], "would overwrite an input"),
    ):
        r = subprocess.run([sys.executable, script, *argv], capture_output=True, text=True, timeout=120)
        assert r.returncode == 2 and "Traceback" not in r.stderr
        assert needle in r.stderr.strip().splitlines()[-1]
    assert rows.read_text() == (ROOT / "docs/results/structural_twins.json").read_text()  # input left as it was
