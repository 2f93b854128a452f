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
