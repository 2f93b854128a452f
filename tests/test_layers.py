"""The import rule of the layout (docs/architecture.md), checked on every import, lazy ones included.

Packages: tribology <- sysid <- model_gen <- robot_sysid <- rl <- ballbot (an arrow means "may import").
Inside sysid, robot_sysid and rl the subpackages have an order of their own (each may import the ones
before it), and no package has an import cycle between its modules.
"""

from __future__ import annotations

import ast
from collections.abc import Iterable, Mapping
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
PACKAGES = ("tribology", "sysid", "model_gen", "robot_sysid", "rl", "ballbot")
SUBLAYERS = {
    "sysid": ("provenance", "output", "report", "signals", "can", "recording", "experiment", "fit", "diagnosis"),
    "robot_sysid": ("recording", "diagnosis"),
    "rl": ("tasks", "randomization", "control", "benchmark", "envs", "policy", "training", "twin"),
}


def module_name(path: str) -> str:
    parts = list(Path(path).with_suffix("").parts)
    if parts[-1] == "__init__":
        parts = parts[:-1]
    return ".".join(parts)


def imports(module: str, source: str, is_package: bool) -> Iterable[tuple[int, str]]:
    """(line, imported module) for every import in ``source``, relative ones resolved."""
    here = module.split(".") if is_package else module.split(".")[:-1]
    for node in ast.walk(ast.parse(source)):
        if isinstance(node, ast.Import):
            for a in node.names:
                yield node.lineno, a.name
        elif isinstance(node, ast.ImportFrom):
            base = node.module or ""
            if node.level:
                up = here[: len(here) - (node.level - 1)]
                base = ".".join([*up, *([base] if base else [])])
            for a in node.names:  # ``from pkg import submodule`` imports the submodule, not what pkg re-exports
                yield node.lineno, f"{base}.{a.name}"


def first_party(target: str, known: set[str]) -> str | None:
    """The first-party module ``target`` names (the longest known prefix), or None."""
    parts = target.split(".")
    for k in range(len(parts), 0, -1):
        name = ".".join(parts[:k])
        if name in known:
            return name
    return None


def unit(module: str) -> str:
    """The layer unit of a module: its top package, or ``pkg.sub`` inside a package with sublayers."""
    parts = module.split(".")
    if parts[0] in SUBLAYERS and len(parts) > 1:
        return f"{parts[0]}.{parts[1]}"
    return parts[0]


def find_cycle(graph: Mapping[str, set[str]]) -> list[str] | None:
    state: dict[str, int] = {}
    stack: list[str] = []

    def visit(n: str) -> list[str] | None:
        state[n] = 1
        stack.append(n)
        for m in sorted(graph.get(n, ())):
            if state.get(m) == 1:
                return stack[stack.index(m) :] + [m]
            if m not in state and (c := visit(m)):
                return c
        stack.pop()
        state[n] = 2
        return None

    for n in sorted(graph):
        if n not in state and (c := visit(n)):
            return c
    return None


def violations(sources: Mapping[str, str]) -> list[str]:
    """Every broken import rule in ``sources`` (repository-relative path -> Python source)."""
    modules = {module_name(p): (p, s) for p, s in sources.items()}
    known = set(modules)
    out: list[str] = []
    graph: dict[str, set[str]] = {}
    for mod, (path, src) in modules.items():
        own = mod.split(".")[0]
        for line, target in imports(mod, src, path.endswith("__init__.py")):
            dep = first_party(target, known)
            if dep is None or dep == mod:
                continue
            top = dep.split(".")[0]
            if PACKAGES.index(top) > PACKAGES.index(own):
                out.append(f"{path}:{line}: {own} imports {dep} (a higher layer)")
                continue
            if top != own:
                continue
            graph.setdefault(mod, set()).add(dep)
            order = SUBLAYERS.get(own)
            mine, theirs = unit(mod), unit(dep)
            if order and mine != theirs and mine != own and theirs != own:
                a, b = mine.split(".")[1], theirs.split(".")[1]
                if a in order and b in order and order.index(b) > order.index(a):
                    out.append(f"{path}:{line}: {mine} imports {theirs} (later in {own}'s order)")
    for pkg in PACKAGES:
        sub = {m: {d for d in ds if d.split(".")[0] == pkg} for m, ds in graph.items() if m.split(".")[0] == pkg}
        if cycle := find_cycle(sub):
            out.append(f"import cycle in {pkg}: {' -> '.join(cycle)}")
    return out


def tree_sources() -> dict[str, str]:
    return {str(p.relative_to(ROOT)): p.read_text() for pkg in PACKAGES for p in (ROOT / pkg).rglob("*.py")}


def test_the_tree_follows_the_import_rule():
    assert violations(tree_sources()) == []


def test_every_subpackage_has_a_place_in_its_order():
    for pkg, order in SUBLAYERS.items():
        present = {
            p.name if p.is_dir() else p.stem
            for p in (ROOT / pkg).iterdir()
            if (p.is_dir() and (p / "__init__.py").exists()) or (p.suffix == ".py" and p.stem != "__init__")
        }
        assert present <= set(order), f"{pkg}: {sorted(present - set(order))} missing from SUBLAYERS"


@pytest.mark.parametrize(
    "path, line, expect",
    [
        ("sysid/fit/problem.py", "from rl import benchmark", "sysid imports rl"),
        ("sysid/recording/base.py", "    from rl.benchmark.evaluate import PAPER", "sysid imports rl.benchmark"),
        ("model_gen/robot.py", "import ballbot.cli", "model_gen imports ballbot"),
        ("sysid/can/protocol.py", "from sysid.fit.report import SCHEMA", "sysid.can imports sysid.fit"),
        ("rl/control/lqr.py", "from ..training import ppo", "rl.control imports rl.training"),
        ("sysid/fit/problem.py", "from sysid.fit.report import SCHEMA", "import cycle in sysid"),
        ("model_gen/names.py", "from model_gen import robot", "import cycle in model_gen"),
        ("model_gen/robot.py", "from robot_sysid.diagnosis import predict", "model_gen imports robot_sysid"),
        (
            "sysid/recording/load.py",
            "    from robot_sysid.recording.recording import RobotRecording",
            "sysid imports robot_sysid",
        ),
        ("tribology/effects.py", "import robot_sysid.recording.columns", "tribology imports robot_sysid"),
        ("robot_sysid/recording/load.py", "from robot_sysid.diagnosis import fit", "robot_sysid.recording imports"),
        ("robot_sysid/diagnosis/fit.py", "from rl.twin import run", "robot_sysid imports rl"),
    ],
)
def test_an_upward_import_is_reported(path, line, expect):
    sources = tree_sources()
    sources[path] = sources[path] + f"\n\ndef _probe():\n{line if line.startswith(' ') else '    ' + line}\n"
    found = violations(sources)
    assert any(expect in v for v in found), found
