"""The mutation check's list stays applicable: each bug's text is in the tree exactly once and its tests exist."""

from __future__ import annotations

import ast
import importlib.util
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]


def _script():
    spec = importlib.util.spec_from_file_location("mutation_check", ROOT / "scripts" / "mutation_check.py")
    module = importlib.util.module_from_spec(spec)
    sys.modules["mutation_check"] = module
    spec.loader.exec_module(module)
    return module


MC = _script()


def test_no_mutation_is_stale():
    assert MC.stale(ROOT) == {}


@pytest.mark.parametrize("mutation", MC.MUTATIONS, ids=[m.name for m in MC.MUTATIONS])
def test_each_mutation_changes_code_and_names_existing_tests(mutation):
    assert mutation.old != mutation.new
    source = (ROOT / mutation.path).read_text()
    mutated = source.replace(mutation.old, mutation.new, 1)
    assert ast.dump(ast.parse(mutated)) != ast.dump(ast.parse(source))  # a real change, not whitespace
    for test in mutation.tests:
        path, _, name = test.partition("::")
        text = (ROOT / path).read_text()
        assert not name or f"def {name.split('[')[0]}(" in text, test


def test_stale_reports_text_that_is_missing_or_repeated(tmp_path):
    (tmp_path / "a.py").write_text("x = 1\nx = 1\n")
    twice = MC.Mutation("twice", "a.py", "x = 1\n", "x = 2\n", (), "")
    gone = MC.Mutation("gone", "a.py", "y = 1\n", "y = 2\n", (), "")
    absent = MC.Mutation("absent", "b.py", "x", "y", (), "")
    found = MC.stale(tmp_path, (twice, gone, absent))
    assert "2 times" in found["twice"] and "0 times" in found["gone"] and "does not exist" in found["absent"]


def test_names_are_unique_and_bad_options_exit_2(capsys):
    names = [m.name for m in MC.MUTATIONS]
    assert len(set(names)) == len(names) >= 10
    assert MC.main(["--only", "no_such_bug"]) == 2
    assert "unknown mutation no_such_bug" in capsys.readouterr().err
