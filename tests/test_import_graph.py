"""The import graph of planner/fleet/daemon, read with ``ast`` (nothing is imported): no circles,
imports only downwards (planner <- fleet <- daemon), and another top-level package only through
its faces: a package's ``__init__`` (``from fleet.mission import FleetMission``) or a module
directly in the top-level package (``fleet.params``, ``fleet.errors``: the shared models).

Every import counts: module level, inside functions (a lazy import is a circle deferred, not
removed) and under ``if TYPE_CHECKING:`` (a circle for the reader and the type checker).
"""

from __future__ import annotations

import ast
import functools
from collections.abc import Iterator
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
PACKAGES = ("planner", "fleet", "daemon")  # in layer order: each may import only earlier ones

Edge = tuple[str, str, int]  # importer, imported module, line
Use = tuple[str, str, str | None, int]  # importer, imported module, name (None: the module), line


def module_files(root: Path = ROOT) -> dict[str, Path]:
    """Dotted module name -> file, for every .py file of the three packages."""
    out: dict[str, Path] = {}
    for pkg in PACKAGES:
        for path in sorted((root / pkg).rglob("*.py")):
            parts = list(path.relative_to(root).with_suffix("").parts)
            if parts[-1] == "__init__":
                parts.pop()
            out[".".join(parts)] = path
    return out


@functools.cache
def _tree(path: Path) -> ast.Module:
    """The module's syntax tree, parsed once for every check."""
    return ast.parse(path.read_text(encoding="utf-8"), str(path))


def _targets(node: ast.Import | ast.ImportFrom, name: str, is_pkg: bool,
             known: dict[str, Path]) -> Iterator[str]:
    if isinstance(node, ast.Import):
        candidates = [a.name for a in node.names]
    else:
        base = node.module or ""
        if node.level:
            pkg = name.split(".") if is_pkg else name.split(".")[:-1]
            pkg = pkg[:len(pkg) - node.level + 1]
            base = ".".join(pkg + ([base] if base else []))
        # `from a import b`: b is a submodule when a.b is a module, else a name in a
        candidates = [f"{base}.{a.name}" if f"{base}.{a.name}" in known else base
                      for a in node.names]
    for target in candidates:
        while target and target not in known:
            target = target.rpartition(".")[0]
        if target and target != name:
            yield target


def import_edges(known: dict[str, Path]) -> list[Edge]:
    """Every (importer, imported, line) between modules of the three packages."""
    edges: list[Edge] = []
    for name, path in known.items():
        for node in ast.walk(_tree(path)):
            if isinstance(node, ast.Import | ast.ImportFrom):
                edges += [(name, t, node.lineno)
                          for t in _targets(node, name, path.name == "__init__.py", known)]
    return edges


def circles(nodes: list[str], edges: list[Edge]) -> list[set[str]]:
    """The strongly connected components with more than one module (Tarjan, iterative)."""
    succ: dict[str, list[str]] = {n: [] for n in nodes}
    for a, b, _ in edges:
        succ[a].append(b)
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    on_stack: set[str] = set()
    out: list[set[str]] = []
    for root in nodes:
        if root in index:
            continue
        work = [(root, iter(succ[root]))]
        index[root] = low[root] = len(index)
        stack.append(root)
        on_stack.add(root)
        while work:
            v, it = work[-1]
            w = next(it, None)
            if w is None:
                work.pop()
                if work:
                    low[work[-1][0]] = min(low[work[-1][0]], low[v])
                if low[v] == index[v]:
                    comp = set()
                    while True:
                        x = stack.pop()
                        on_stack.discard(x)
                        comp.add(x)
                        if x == v:
                            break
                    if len(comp) > 1:
                        out.append(comp)
            elif w not in index:
                index[w] = low[w] = len(index)
                stack.append(w)
                on_stack.add(w)
                work.append((w, iter(succ[w])))
            elif w in on_stack:
                low[v] = min(low[v], index[w])
    return out


def name_uses(known: dict[str, Path]) -> list[Use]:
    """Every absolute import of a module of the three packages, with the name taken from it."""
    uses: list[Use] = []
    for name, path in known.items():
        for node in ast.walk(_tree(path)):
            if isinstance(node, ast.Import):
                for a in node.names:
                    target = a.name
                    while target and target not in known:
                        target = target.rpartition(".")[0]
                    if target:
                        uses.append((name, target, None, node.lineno))
            elif isinstance(node, ast.ImportFrom) and node.level == 0 and node.module:
                for a in node.names:
                    sub = f"{node.module}.{a.name}"
                    if sub in known:
                        uses.append((name, sub, None, node.lineno))
                        continue
                    target = node.module
                    while target and target not in known:
                        target = target.rpartition(".")[0]
                    if target:
                        uses.append((name, target, a.name, node.lineno))
    return uses


def is_face(module: str, known: dict[str, Path]) -> bool:
    """A package's ``__init__``, or a module directly in a top-level package."""
    return known[module].name == "__init__.py" or module.count(".") == 1


def internals_used(known: dict[str, Path]) -> list[str]:
    """Imports of another top-level package's non-face modules. Allowed: a module's namesake
    (``from planner.mission.replan import replan``): a face cannot carry it, its package
    attribute of that name being the submodule."""
    bad = []
    for a, b, what, line in sorted(name_uses(known), key=lambda u: (u[0], u[3])):
        if a.split(".")[0] == b.split(".")[0] or is_face(b, known):
            continue
        if what is not None and what == b.rpartition(".")[2]:
            continue
        bad.append(f"{a} (line {line}): {b}" + (f" import {what}" if what else " (the module)"))
    return bad


@pytest.fixture(scope="module")
def graph() -> tuple[dict[str, Path], list[Edge]]:
    known = module_files()
    return known, import_edges(known)


def test_the_graph_is_read(graph: tuple[dict[str, Path], list[Edge]]) -> None:
    known, edges = graph
    assert {"planner.traj.trajectory", "fleet.sim.autopilot", "daemon.reports.report"} <= set(known)
    pairs = {(a, b) for a, b, _ in edges}
    assert ("planner.traj.trajectory", "planner.traj.build") in pairs
    assert ("fleet.sim.autopilot", "fleet.sim.failsafes") in pairs


def test_no_import_circles(graph: tuple[dict[str, Path], list[Edge]]) -> None:
    known, edges = graph
    bad = []
    for comp in circles(list(known), edges):
        lines = [f"  {a} -> {b} (line {n})" for a, b, n in edges if a in comp and b in comp]
        bad.append(f"circle {sorted(comp)}:\n" + "\n".join(lines))
    assert not bad, "\n".join(bad)


def test_imports_only_go_down(graph: tuple[dict[str, Path], list[Edge]]) -> None:
    _, edges = graph
    layer = {pkg: i for i, pkg in enumerate(PACKAGES)}
    up = [f"{a} -> {b} (line {n})" for a, b, n in edges
          if layer[b.split(".")[0]] > layer[a.split(".")[0]]]
    assert not up, "upward imports (planner <- fleet <- daemon):\n" + "\n".join(up)


def test_the_checker_finds_a_circle_and_an_upward_import(tmp_path: Path) -> None:
    for pkg in PACKAGES:
        (tmp_path / pkg).mkdir()
        (tmp_path / pkg / "__init__.py").write_text("")
    (tmp_path / "planner" / "a.py").write_text("from planner import b\n")
    (tmp_path / "planner" / "b.py").write_text(
        "from typing import TYPE_CHECKING\nif TYPE_CHECKING:\n    from .a import x\n")
    (tmp_path / "fleet" / "c.py").write_text("def f():\n    import daemon.d\n")
    (tmp_path / "daemon" / "d.py").write_text("")
    known = module_files(tmp_path)
    edges = import_edges(known)
    assert circles(list(known), edges) == [{"planner.a", "planner.b"}]
    assert ("fleet.c", "daemon.d", 2) in edges


def test_other_packages_are_imported_through_their_faces(
        graph: tuple[dict[str, Path], list[Edge]]) -> None:
    known, _ = graph
    bad = internals_used(known)
    assert not bad, ("imports of another package's internals (use its face, the subpackage's "
                     "__init__; `bash deploy/dev.sh faces` rewrites them):\n" + "\n".join(bad))


def test_the_checker_finds_an_import_of_internals(tmp_path: Path) -> None:
    for pkg in PACKAGES:
        (tmp_path / pkg).mkdir()
        (tmp_path / pkg / "__init__.py").write_text("")
    (tmp_path / "planner" / "sub").mkdir()
    (tmp_path / "planner" / "sub" / "__init__.py").write_text("from planner.sub.mod import f\n")
    (tmp_path / "planner" / "sub" / "mod.py").write_text("def f(): ...\ndef mod(): ...\n")
    (tmp_path / "planner" / "params.py").write_text("")
    (tmp_path / "planner" / "user.py").write_text("from planner.sub.mod import f\n")
    (tmp_path / "fleet" / "ok.py").write_text(
        "from planner.sub import f\nfrom planner import params\nfrom planner.params import x\n"
        "from planner.sub.mod import mod\n")
    (tmp_path / "fleet" / "bad.py").write_text(
        "from planner.sub.mod import f\ndef g():\n    import planner.sub.mod\n"
        "from planner.sub import mod\n")
    bad = internals_used(module_files(tmp_path))
    assert bad == ["fleet.bad (line 1): planner.sub.mod import f",
                   "fleet.bad (line 3): planner.sub.mod (the module)",
                   "fleet.bad (line 4): planner.sub.mod (the module)"]
