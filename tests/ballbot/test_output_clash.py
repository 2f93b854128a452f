"""No output overwrites an input or another output of the same command: one line naming both, exit 2, the
input untouched byte for byte (checked before any work); JSON and MJCF writes go through a renamed temporary."""

from __future__ import annotations

import gzip
import json
import os
import shutil
from pathlib import Path

import pytest

from ballbot.cli import main
from ballbot.paths import OutputPathError, distinct_outputs, same_file
from sysid.output import write_atomic, write_json
from tests.conftest import FIT_REPORT

ROOT = Path(__file__).resolve().parents[2]
CSV = ROOT / "data" / "recordings" / "ramp_synthetic_a.csv"
SERVO = sorted((ROOT / "data" / "recordings" / "bam_xl330").glob("*.json.gz"))[0]
ROBOT_TOML = ROOT / "data" / "robots" / "small_ballbot.toml"


@pytest.fixture(scope="module")
def robot_mcap(tmp_path_factory) -> Path:
    """A 3 s robot recording of the emulated twin (MCAP)."""
    from rl.twin import BalanceScript, TwinRunOptions, nominal_setup, parse_effects, run_twin
    from robot_sysid.recording import write_robot_mcap

    rec = run_twin(
        None, parse_effects([]), BalanceScript(seed=1, duration=3.0), TwinRunOptions(seed=1), setup=nominal_setup(None)
    )
    path = tmp_path_factory.mktemp("robot") / "rec.mcap"
    write_robot_mcap(rec, path)
    return path


def _files(tmp: Path, robot_mcap: Path) -> dict[str, Path]:
    out = {"csv": tmp / "rec.csv", "mcap": tmp / "rec.mcap", "toml": tmp / "robot.toml"}
    shutil.copy(CSV, out["csv"])
    shutil.copy(robot_mcap, out["mcap"])
    shutil.copy(ROBOT_TOML, out["toml"])
    out["servo"] = tmp / "servo.json"
    out["servo"].write_bytes(gzip.decompress(SERVO.read_bytes()))
    out["fit"] = tmp / "fit.json"
    out["fit"].write_text(json.dumps(FIT_REPORT))
    os.link(out["csv"], tmp / "link.csv")
    out["link"] = tmp / "link.csv"
    return out


CASES = [  # argv with {name} for a file of _files, the file that must stay untouched, words of the line
    (["fit", "{csv}", "--json", "{csv}"], "csv", "--json"),
    (["diagnose", "{mcap}", "--write-model", "{mcap}"], "mcap", "--write-model"),
    (["diagnose", "{mcap}", "--json", "{out}", "--write-model", "{out}"], None, "is also --json"),
    (["gen", "--robot-config", "{toml}", "--out", "{toml}"], "toml", "--robot-config"),
    (["gen", "--bench", "--out", "{out}", "--json", "{out}"], None, "is also --out"),
    (["diagnose", "{servo}", "--json", "{servo}"], "servo", "input recording"),
    (["diagnose", "{csv}", "--fit", "{fit}", "--json", "{fit}"], "fit", "--fit report"),
    (["fit", "{csv}", "--json", "{link}"], "csv", "input recording"),  # a hard link to the input
    (["fit", "{csv}", "--plots", "{csv}"], "csv", "--plots"),
    (["diagnose", "{mcap}", "--robot-config", "{toml}", "--json", "{toml}"], "toml", "--robot-config"),
    (["lqr", "--model", "{toml}", "--json", "{toml}"], "toml", "--model"),  # checked before the model is read
    (
        ["eval", "--controller", "lqr", "--task", "station", "--level", "1", "--model", "{toml}", "--plot", "{toml}"],
        "toml",
        "--model",
    ),
    (
        ["eval", "--controller", "lqr", "--task", "station", "--level", "1", "--json", "{out}", "--markdown", "{out}"],
        None,
        "is also --json",
    ),
]


@pytest.mark.parametrize("index", range(len(CASES)))
def test_output_onto_an_input_or_output_is_refused(tmp_path, capsys, robot_mcap, index):
    files = _files(tmp_path, robot_mcap)
    argv_t, keep, words = CASES[index]
    names = {k: str(v) for k, v in files.items()} | {"out": str(tmp_path / "out.xml")}
    argv = [a.format(**names) for a in argv_t]
    before = {k: v.read_bytes() for k, v in files.items()}
    listing = sorted(os.listdir(tmp_path))
    rc = main(argv)
    out, err = capsys.readouterr()
    lines = err.strip().splitlines()
    assert rc == 2 and len(lines) == 1 and words in lines[0], err
    assert "internal error" not in err and out == ""
    assert {k: v.read_bytes() for k, v in files.items()} == before  # every input byte for byte
    assert sorted(os.listdir(tmp_path)) == listing  # nothing written
    if keep:
        assert Path(names[keep]).name in lines[0]


def test_symlink_and_relative_paths_are_the_same_file(tmp_path, monkeypatch):
    target = tmp_path / "a.json"
    target.write_text("{}")
    (tmp_path / "alias.json").symlink_to(target)
    monkeypatch.chdir(tmp_path)
    assert same_file(Path("alias.json"), target)
    assert same_file(Path("sub/../a.json"), target)
    assert not same_file(Path("b.json"), target)  # neither stat nor path says so
    with pytest.raises(OutputPathError, match="--json alias.json is the input recording"):
        distinct_outputs([("--json", "alias.json")], [("input recording", [str(target)])])
    distinct_outputs([("--json", "b.json"), ("--plots", None)], [("input recording", ["a.json"]), ("--fit", None)])


def test_write_atomic_replaces_whole_file_and_leaves_no_temporary(tmp_path):
    path = tmp_path / "sub" / "r.json"
    write_json(path, {"x": float("nan"), "y": (1, 2)})
    assert json.loads(path.read_text()) == {"x": None, "y": [1, 2]}
    link = tmp_path / "hard.json"
    os.link(path, link)
    write_atomic(path, "new\n")
    assert path.read_text() == "new\n" and json.loads(link.read_text())["y"] == [1, 2]  # a new file, renamed
    assert sorted(p.name for p in path.parent.iterdir()) == ["r.json"]
    assert oct(path.stat().st_mode & 0o777) == oct(0o666 & ~_umask())


def test_write_atomic_keeps_the_old_file_when_writing_fails(tmp_path):
    path = tmp_path / "r.json"
    path.write_text("old")
    with pytest.raises(TypeError):
        write_atomic(path, None)  # type: ignore[arg-type]
    assert path.read_text() == "old" and sorted(os.listdir(tmp_path)) == ["r.json"]


def _umask() -> int:
    mask = os.umask(0)
    os.umask(mask)
    return mask
