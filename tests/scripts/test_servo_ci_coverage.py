"""scripts/servo_ci_coverage.py refuses a family count that is not a positive whole number: one line, exit 2."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]


@pytest.mark.parametrize("arg", ["x", "0", "-3", "2.5"])
def test_a_bad_family_count_is_one_line_and_exit_2(arg):
    r = subprocess.run(
        [sys.executable, str(ROOT / "scripts/servo_ci_coverage.py"), arg], capture_output=True, text=True, timeout=60
    )
    lines = r.stderr.strip().splitlines()
    assert r.returncode == 2 and len(lines) == 1 and "positive whole number" in lines[0]
