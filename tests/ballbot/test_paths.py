"""Output options are checked before any work: one line naming the option, exit 2, nothing computed or written."""

from __future__ import annotations

import os
from pathlib import Path

import pytest

from ballbot.cli import main

ROOT = Path(__file__).resolve().parents[2]
CSV = str(ROOT / "data" / "recordings" / "ramp_synthetic_a.csv")


def _cases(tmp: Path):
    a_dir, a_file = tmp / "adir", tmp / "afile.txt"
    return [
        (["fit", CSV, "--json", str(a_dir)], "--json", "is a directory"),
        (["fit", CSV, "--plots", str(a_file)], "--plots", "is a file"),
        (["fit", CSV, "--json", str(a_file / "x.json")], "--json", "is a file, not a directory"),
        (["diagnose", CSV, "--json", str(a_dir)], "--json", "is a directory"),
        (["diagnose", CSV, "--plots", str(a_file)], "--plots", "is a file"),
        (["diagnose", CSV, "--write-model", str(a_dir)], "--write-model", "is a directory"),
        (["gen", "--bench", "--out", str(a_dir)], "--out", "is a directory"),
        (["gen", "--bench", "--out", str(tmp / "m.xml"), "--json", str(a_dir)], "--json", "is a directory"),
        (["lqr", "--model", str(tmp / "none.xml"), "--json", str(a_dir)], "--json", "is a directory"),
        (["log", "--motors", "1", "--out", str(tmp / "old.mcap")], "--out", "pass --force to overwrite"),
        (["demo", "--out", str(a_file)], "--out", "is a file"),
        (["train", "--task", "velocity", "--model", str(tmp / "m.xml"), "--out", str(a_file)], "--out", "is a file"),
        (
            ["train", "--task", "velocity", "--model", str(tmp / "m.xml"), "--out", str(a_file / "run")],
            "--out",
            "not a",
        ),
        (
            ["eval", "--controller", "lqr", "--task", "station", "--level", "1", "--json", str(a_dir)],
            "--json",
            "is a directory",
        ),
        (
            ["eval", "--controller", "lqr", "--task", "station", "--level", "1", "--plot", str(a_dir)],
            "--plot",
            "is a directory",
        ),
    ]


@pytest.mark.parametrize("index", range(15))
def test_bad_output_path_is_refused_before_work(tmp_path, capsys, index):
    (tmp_path / "adir").mkdir()
    (tmp_path / "afile.txt").write_text("keep")
    (tmp_path / "old.mcap").write_bytes(b"recorded data")
    argv, option, words = _cases(tmp_path)[index]
    before = sorted(os.listdir(tmp_path))
    rc = main(argv)
    out, err = capsys.readouterr()
    lines = err.strip().splitlines()
    assert rc == 2 and len(lines) == 1 and option in lines[0] and words in lines[0], err
    assert out == ""  # no table, no model, no report: the check came first
    assert sorted(os.listdir(tmp_path)) == before and (tmp_path / "old.mcap").read_bytes() == b"recorded data"
    assert list((tmp_path / "adir").iterdir()) == []


def test_missing_parents_are_created_like_everywhere(tmp_path, capsys):
    rc = main(["fit", CSV, "--json", str(tmp_path / "a" / "b" / "fit.json")])
    assert rc == 0 and (tmp_path / "a" / "b" / "fit.json").exists()
