"""Long property-test run of the recording and fit-report readers (the CI suite runs 200 examples per reader).

    python scripts/fuzz_readers.py [--examples 5000] [--random]

``--random`` draws new examples each run (CI's are reproducible); a failure prints the
smallest mutation that breaks a reader, which belongs in tests/sysid/recording/.
"""

from __future__ import annotations

import argparse
import os
import subprocess
import sys
from pathlib import Path

TESTS = Path(__file__).resolve().parents[1] / "tests" / "sysid" / "recording" / "test_fuzz_readers.py"


def main() -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--examples", type=int, default=5000, help="examples per reader (default 5000)")
    p.add_argument("--random", action="store_true", help="new random examples instead of the reproducible ones")
    args = p.parse_args()
    if args.examples < 1:
        p.error("--examples must be at least 1")
    env = {**os.environ, "BALLBOT_FUZZ_EXAMPLES": str(args.examples)}
    if args.random:
        env["BALLBOT_FUZZ_RANDOM"] = "1"
    return subprocess.call([sys.executable, "-m", "pytest", "-q", "-p", "no:cacheprovider", str(TESTS)], env=env)


if __name__ == "__main__":
    raise SystemExit(main())
