"""The layout's rules (docs/architecture.md): imports point one way, no cycles, docs match the tree."""

from __future__ import annotations

import ast
import re
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
PACKAGES = (
    "oal_description", "oal_gait", "oal_driver", "oal_tracking", "oal_control", "oal_sim", "oal_bringup",
)
# What each package may import of the project (besides itself); docs/architecture.md draws it.
ALLOWED = {
    "oal_description": set(),
    "oal_gait": {"oal_description"},
    "oal_driver": {"oal_description"},
    "oal_tracking": {"oal_description", "oal_gait"},
    "oal_control": {"oal_description", "oal_gait", "oal_tracking"},
    "oal_sim": {"oal_description", "oal_gait", "oal_driver", "oal_tracking", "oal_control"},
    "oal_bringup": {"oal_description", "oal_gait", "oal_driver", "oal_tracking", "oal_control", "oal_sim"},
}


def _modules() -> dict[str, Path]:
    out = {}
    for pkg in PACKAGES:
        for path in (ROOT / pkg / pkg).rglob("*.py"):
            parts = path.relative_to(ROOT / pkg).with_suffix("").parts
            name = ".".join(parts[:-1] if parts[-1] == "__init__" else parts)
            out[name] = path
    return out


MODULES = _modules()


def _imports(path: Path) -> set[str]:
    """Every project module a file imports, at any depth (function-level imports included)."""
    found: set[str] = set()
    for node in ast.walk(ast.parse(path.read_text())):
        names: list[str] = []
        if isinstance(node, ast.Import):
            names = [a.name for a in node.names]
        elif isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
            names = [node.module] + [f"{node.module}.{a.name}" for a in node.names]
        found.update(n for n in names if n in MODULES)
    return found


GRAPH = {name: _imports(path) for name, path in MODULES.items()}


def test_every_package_is_found():
    assert {m.split(".")[0] for m in MODULES} == set(PACKAGES)


def test_no_relative_imports():
    rel = [f"{p.relative_to(ROOT)}:{n.lineno}" for p in MODULES.values()
           for n in ast.walk(ast.parse(p.read_text())) if isinstance(n, ast.ImportFrom) and n.level]
    assert rel == []


@pytest.mark.parametrize("pkg", PACKAGES)
def test_imports_point_one_way(pkg):
    wrong = sorted(f"{m} -> {dep}" for m, deps in GRAPH.items() if m.split(".")[0] == pkg
                   for dep in deps if dep.split(".")[0] not in ALLOWED[pkg] | {pkg})
    assert wrong == []


def test_driver_and_bridge_stay_small():
    """The servo driver imports nothing of gait design; the bridge nothing of the driver."""
    driver = {d for m, deps in GRAPH.items() if m.startswith("oal_driver") for d in deps}
    tracking = {d for m, deps in GRAPH.items() if m.startswith("oal_tracking") for d in deps}
    assert not any(d.startswith("oal_gait") for d in driver)
    assert not any(d.startswith("oal_driver") for d in tracking)


def test_no_import_cycle():
    # a package's __init__ is an ancestor of its modules, not an import edge worth a cycle
    graph = {m: {d for d in deps if not m.startswith(d + ".")} for m, deps in GRAPH.items()}
    state: dict[str, int] = {}
    cycles: list[list[str]] = []

    def visit(node: str, stack: list[str]) -> None:
        state[node] = 1
        for dep in sorted(graph[node]):
            if state.get(dep) == 1:
                cycles.append(stack[stack.index(dep):] + [dep])
            elif dep not in state:
                visit(dep, [*stack, dep])
        state[node] = 2

    for name in sorted(graph):
        if name not in state:
            visit(name, [name])
    assert cycles == []


def test_architecture_doc_names_only_modules_that_exist():
    text = (ROOT / "docs" / "architecture.md").read_text()
    named = set(re.findall(r"`(oal_\w+/[\w/{},]+\.py)`", text))
    assert named, "docs/architecture.md names no module"
    missing = []
    for ref in named:
        pkg, rest = ref.split("/", 1)
        m = re.fullmatch(r"(.*?)\{([\w,]+)\}\.py", rest)
        paths = [f"{m.group(1)}{n}.py" for n in m.group(2).split(",")] if m else [rest]
        missing += [f"{pkg}/{p}" for p in paths if not (ROOT / pkg / pkg / p).is_file()]
    assert missing == []


def test_readme_layout_lists_every_package():
    readme = (ROOT / "README.md").read_text()
    assert all(f"| `{pkg}/` |" in readme for pkg in PACKAGES)
