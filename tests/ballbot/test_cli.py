"""The dispatcher: lazy subcommand imports (the motor side never loads the RL stack), the command table's order."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest

from ballbot.cli import COMMANDS, main

ROOT = Path(__file__).resolve().parents[2]
RL_STACK = ("torch", "stable_baselines3", "gymnasium")


def _modules_after(argv: list[str], cwd: Path) -> dict:
    code = (
        "import json, sys\n"
        "from ballbot.cli import main\n"
        f"rc = main({argv!r})\n"
        f"print(json.dumps({{'rc': rc, 'loaded': [m for m in {list(RL_STACK)!r} if m in sys.modules]}}))\n"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=300, cwd=cwd)
    return json.loads(out.stdout.strip().splitlines()[-1])


@pytest.mark.parametrize(
    "argv",
    [
        ["fit", str(ROOT / "data" / "recordings" / "ramp_synthetic_a.csv")],
        ["gen", "--bench", "--out", "bench.xml", "--speed-seconds", "0"],
    ],
    ids=["fit", "gen"],
)
def test_motor_side_commands_do_not_load_the_rl_stack(argv, tmp_path):
    res = _modules_after(argv, tmp_path)
    assert res["rc"] == 0 and res["loaded"] == []


def test_command_table_is_in_data_flow_order_and_lives_in_the_command_layer():
    assert list(COMMANDS) == ["log", "fit", "diagnose", "gen", "lqr", "train", "eval", "demo"]
    assert all(module.startswith("ballbot.") for module, _ in COMMANDS.values())


def test_unknown_command_is_one_line_and_exit_2(capsys):
    with pytest.raises(SystemExit) as exc:
        main(["frobnicate"])
    assert exc.value.code == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "invalid choice" in err[0]
