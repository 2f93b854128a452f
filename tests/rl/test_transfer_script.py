"""Bad options of scripts/robot_transfer.py end in one line and a non-zero exit, before any stage runs."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]


def test_bad_ppo_seeds_and_cases_are_refused_in_one_line_before_any_stage(tmp_path: Path):
    script = str(ROOT / "scripts" / "robot_transfer.py")
    out = tmp_path / "transfer"
    for argv, needle in (
        (["--ppo-seeds", "0,x"], "--ppo-seeds '0,x'"),
        (["--cases", "latency,nowhere"], "unknown case(s) nowhere"),
    ):
        r = subprocess.run([sys.executable, script, "--out", str(out), *argv], capture_output=True, text=True,
                           timeout=120)  # fmt: skip
        assert r.returncode != 0
        assert r.stderr.strip().count("\n") == 0 and needle in r.stderr and "Traceback" not in r.stderr
        assert not out.exists()  # refused before the first stage wrote anything
