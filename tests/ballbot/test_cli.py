"""The dispatcher: lazy subcommand imports (the motor side never loads the RL stack), the command table's order;
``--plots`` on servo logs through ``ballbot fit`` and ``ballbot diagnose``."""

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
    assert list(COMMANDS) == ["log", "fit", "diagnose", "gen", "lqr", "train", "sweep", "eval", "demo"]
    assert all(module.startswith("ballbot.") for module, _ in COMMANDS.values())


def test_unknown_command_is_one_line_and_exit_2(capsys):
    with pytest.raises(SystemExit) as exc:
        main(["frobnicate"])
    assert exc.value.code == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "invalid choice" in err[0]


def test_fit_and_diagnose_plots_of_servo_logs(tmp_path, capsys, monkeypatch):
    """Two short emulated servo logs (kp 8 and 32): both commands write their PNGs and say where."""
    from functools import partial

    import sysid.diagnosis.servo
    from sysid.experiment.servo import emulated_servo_log
    from sysid.recording.bam_json import write_bam_json

    paths = []
    for kp in (8.0, 32.0):
        rec, load = emulated_servo_log("mx64", kp, "lift_and_drop", seed=0, firmware_hz=250.0, duration=3.0)
        paths.append(str(write_bam_json(tmp_path / f"mx64_kp{kp:g}.json", rec, load)))
    # the baseline alone: the candidates' screen is the diagnosis' own tests' business, and slow
    monkeypatch.setattr(
        sysid.diagnosis.servo, "diagnose_servo", partial(sysid.diagnosis.servo.diagnose_servo, effects=())
    )
    for argv, names in (
        (["fit", *paths, "--holdout-by", "kp"], ["fit_motor1_position.png", "fit_motor1_position_error.png"]),
        (["diagnose", *paths], ["servo_diagnosis_position.png", "servo_diagnosis_position_error.png"]),
    ):
        out = tmp_path / argv[0]
        assert main([*argv, "--plots", str(out)]) == 0
        printed = [ln for ln in capsys.readouterr().out.splitlines() if ln.startswith("plots: ")]
        assert printed == ["plots: " + ", ".join(str(out / n) for n in names)], printed
        for name in names:
            data = (out / name).read_bytes()
            assert data[:8] == b"\x89PNG\r\n\x1a\n" and len(data) > 10_000, name


@pytest.mark.parametrize(
    "option", [["--seed", "0"], ["--jitter", "0"], ["--seed", "3"]], ids=["seed0", "jitter0", "seed3"]
)
def test_twin_options_with_a_motor_experiment_are_refused_even_when_zero(option, capsys):
    """``--seed 0`` and ``--jitter 0`` are given options too (0 == False must not let them through)."""
    rc = main(["log", "--experiment", "ramp", "--dry-run", *option])
    err = capsys.readouterr().err.strip().splitlines()
    assert rc == 2 and len(err) == 1 and f"{option[0]} applies only to --experiment balance" in err[0]


@pytest.mark.parametrize(
    "option", [["--peak", "0.3"], ["--cycles", "0"], ["--emulate-param", "Ds=0.1"]], ids=["peak", "cycles0", "param"]
)
def test_motor_options_with_the_balance_twin_are_refused(option, capsys):
    """A motor-profile option (a number, 0 included, or a repeatable one) with ``--experiment balance``: one line."""
    rc = main(["log", "--experiment", "balance", "--dry-run", *option])
    err = capsys.readouterr().err.strip().splitlines()
    assert rc == 2 and len(err) == 1 and f"{option[0]} applies to the motor experiments, not balance" in err[0]
