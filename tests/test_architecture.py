"""The package's shape: no import circles, no private names across modules, rooms of a
readable size, a light command line. These read the source (AST), so they fail the moment a
change breaks the layering, whatever the tests of behaviour say."""
from __future__ import annotations

import ast
import subprocess
import sys
from pathlib import Path

import pytest

PKG = Path(__file__).resolve().parents[1] / "rdkit_dance"
ROOT = PKG.parent

#: The most lines a module may have (STYLE: 150-500, 600 at most).
MAX_LINES = 600


def _module_name(path: Path) -> str:
    rel = path.relative_to(ROOT).with_suffix("")
    parts = list(rel.parts)
    if parts[-1] == "__init__":
        parts = parts[:-1]
    return ".".join(parts)


def _modules() -> dict[str, Path]:
    return {_module_name(p): p for p in sorted(PKG.rglob("*.py"))}


def _resolve(mod: str, is_pkg: bool, node: ast.ImportFrom) -> str:
    if node.level == 0:
        return node.module or ""
    base = mod.split(".") if is_pkg else mod.split(".")[:-1]
    base = base[: len(base) - (node.level - 1)]
    return ".".join(base + ([node.module] if node.module else []))


def _imports(mods: dict[str, Path]) -> dict[str, set[tuple[str, str]]]:
    """module -> {(imported module, imported name or '')}, function-level imports included."""
    out: dict[str, set[tuple[str, str]]] = {}
    for mod, path in mods.items():
        tree = ast.parse(path.read_text())
        deps: set[tuple[str, str]] = set()
        for node in ast.walk(tree):
            if isinstance(node, ast.ImportFrom):
                target = _resolve(mod, path.name == "__init__.py", node)
                for alias in node.names:
                    sub = f"{target}.{alias.name}"
                    if sub in mods:          # "from . import x" where x is a module
                        deps.add((sub, ""))
                    else:
                        deps.add((target, alias.name))
            elif isinstance(node, ast.Import):
                for alias in node.names:
                    deps.add((alias.name, ""))
        out[mod] = {(m, n) for m, n in deps if m.startswith("rdkit_dance")}
    return out


def _edges(mods: dict[str, Path]) -> dict[str, set[str]]:
    graph = {m: set() for m in mods}
    for mod, deps in _imports(mods).items():
        for target, _ in deps:
            if target in mods and target != mod:
                graph[mod].add(target)
    # A package's __init__ re-exports its children: importing a child runs the parent,
    # but that is Python's doing, not a dependency the child declared.
    return graph


def _cycles(graph: dict[str, set[str]]) -> list[list[str]]:
    """Strongly connected components with more than one module (Tarjan)."""
    index, low, stack, on, comps = {}, {}, [], set(), []
    counter = [0]

    def visit(v: str) -> None:
        index[v] = low[v] = counter[0]
        counter[0] += 1
        stack.append(v)
        on.add(v)
        for w in graph[v]:
            if w not in index:
                visit(w)
                low[v] = min(low[v], low[w])
            elif w in on:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            comp = []
            while True:
                w = stack.pop()
                on.discard(w)
                comp.append(w)
                if w == v:
                    break
            if len(comp) > 1:
                comps.append(sorted(comp))

    sys.setrecursionlimit(10000)
    for v in graph:
        if v not in index:
            visit(v)
    return comps


def test_no_import_circles():
    mods = _modules()
    graph = _edges(mods)
    # A subpackage importing its own __init__ (or the parent package) is not a layering
    # circle; every other circle is.
    for m in graph:
        graph[m] = {t for t in graph[m]
                    if not (m.startswith(t + ".") or t == "rdkit_dance")}
    assert _cycles(graph) == []


def test_checker_finds_a_circle():
    # The checker itself can fail: a two-module circle is reported.
    assert _cycles({"a": {"b"}, "b": {"a"}, "c": set()}) == [["a", "b"]]


def test_no_private_names_across_modules():
    mods = _modules()
    bad = []
    for mod, deps in _imports(mods).items():
        for target, name in deps:
            if name.startswith("_") and not name.startswith("__") and target != mod:
                bad.append(f"{mod} imports {target}.{name}")
    assert bad == []


def test_tests_use_public_names_only():
    mods = _modules()
    bad = []
    for path in sorted((ROOT / "tests").rglob("*.py")):
        tree = ast.parse(path.read_text())
        for node in ast.walk(tree):
            if isinstance(node, ast.ImportFrom) and (node.module or "").startswith("rdkit_dance"):
                bad += [f"{path.name}: {node.module}.{a.name}" for a in node.names
                        if a.name.startswith("_") and not a.name.startswith("__")]
            if isinstance(node, ast.Attribute) and node.attr.startswith("_") \
                    and not node.attr.startswith("__") and isinstance(node.value, ast.Name) \
                    and any(node.value.id == m.rsplit(".", 1)[-1] for m in mods):
                bad.append(f"{path.name}:{node.lineno}: {node.value.id}.{node.attr}")
    assert bad == []


def test_modules_fit_a_room():
    long = {m: n for m, p in _modules().items()
            if (n := len(p.read_text().splitlines())) > MAX_LINES}
    assert long == {}


def test_cli_help_imports_no_torch():
    code = ("import sys; from rdkit_dance.cli import build_parser; build_parser(); "
            "heavy = [m for m in ('torch', 'librosa', 'pyvista', 'vtk', 'matplotlib') "
            "if m in sys.modules]; print(heavy); sys.exit(1 if heavy else 0)")
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, cwd=ROOT)
    assert r.returncode == 0, r.stdout + r.stderr


def test_import_rdkit_dance_is_light():
    code = ("import sys, rdkit_dance; "
            "heavy = [m for m in ('torch', 'librosa', 'pyvista', 'vtk', 'matplotlib', 'networkx') "
            "if m in sys.modules]; print(heavy); sys.exit(1 if heavy else 0)")
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, cwd=ROOT)
    assert r.returncode == 0, r.stdout + r.stderr


@pytest.mark.parametrize("name", ["TOP_RATE", "BOTTOM_RATE"])
def test_code_rates_defined_once(name):
    defs = []
    for mod, path in _modules().items():
        for node in ast.parse(path.read_text()).body:
            targets = []
            if isinstance(node, ast.Assign):
                for t in node.targets:
                    targets += t.elts if isinstance(t, ast.Tuple) else [t]
            elif isinstance(node, ast.AnnAssign):
                targets = [node.target]
            if any(isinstance(t, ast.Name) and t.id == name for t in targets):
                defs.append(mod)
    assert defs == ["rdkit_dance.skeleton"]


def test_overview_lists_every_module():
    # docs/overview.md is the package map a newcomer reads: every module is on it.
    text = (ROOT / "docs" / "overview.md").read_text()
    missing = []
    for mod, path in _modules().items():
        parts = mod.split(".")[1:]
        if not parts or path.name == "__main__.py":
            continue
        if path.name == "__init__.py":
            wanted = [parts[-1] + "/"]                      # a subpackage: ``audio/``
        elif len(parts) == 1:
            wanted = [parts[0] + ".py"]                     # a top-level module
        else:
            wanted = [parts[0] + "/", parts[-1] + ".py"]    # a room of a subpackage
        if not all(w in text for w in wanted):
            missing.append(mod)
    assert missing == []
