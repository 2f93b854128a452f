"""SIGTERM during ``ballbot diagnose`` ends like SIGINT in one line (exit 143, no report written), and a
``train --seed`` outside the trainer's range is one line before anything is written."""

from __future__ import annotations

import os
import signal
import threading

import pytest

from ballbot.cli import main


@pytest.fixture(scope="module")
def robot_mcap(tmp_path_factory):
    """A 3 s robot recording of the emulated twin (MCAP); its diagnosis takes several seconds."""
    from rl.twin import BalanceScript, TwinRunOptions, nominal_setup, parse_effects, run_twin
    from robot_sysid.recording import write_robot_mcap

    rec = run_twin(
        None, parse_effects([]), BalanceScript(seed=1, duration=3.0), TwinRunOptions(seed=1), setup=nominal_setup(None)
    )
    path = tmp_path_factory.mktemp("robot") / "rec.mcap"
    write_robot_mcap(rec, path)
    return path


def test_sigterm_during_diagnose_is_one_line_and_exit_143(tmp_path, capsys, robot_mcap):
    before = robot_mcap.read_bytes()
    report = tmp_path / "report.json"
    timer = threading.Timer(2.0, os.kill, (os.getpid(), signal.SIGTERM))  # the diagnosis itself takes ~7 s
    timer.start()
    try:
        rc = main(["diagnose", str(robot_mcap), "--json", str(report)])
    finally:
        timer.cancel()
    err = capsys.readouterr().err
    lines = [ln for ln in err.strip().splitlines() if ": warning: " not in ln]
    assert rc == 143 and lines == ["ballbot diagnose: interrupted by SIGTERM"], err
    assert not report.exists() and robot_mcap.read_bytes() == before
    assert signal.getsignal(signal.SIGTERM) is signal.SIG_DFL  # the handler is the caller's again


@pytest.mark.parametrize("seed", ["4294967296", str(2**64)])
def test_train_seed_beyond_the_trainers_range_is_one_line(tmp_path, capsys, seed):
    out = tmp_path / "run"
    model = tmp_path / "m.xml"
    rc = main(["train", "--task", "velocity", "--model", str(model), "--out", str(out), "--seed", seed])
    err = capsys.readouterr().err.strip().splitlines()
    assert rc == 2 and len(err) == 1 and "--seed must be at most 2**32 - 1 = 4294967295" in err[0], err
    assert not out.exists()


def test_the_largest_seed_passes_the_range_check():
    from rl.training.config import SEED_MAX, check_ranges

    check_ranges(seed=SEED_MAX)
    assert SEED_MAX == 2**32 - 1
