"""Give every subpackage of planner/fleet/daemon a public face and route imports through it.

A developer tool (not part of the product): run it after adding a module or a public name, and
after merging branches that did, then ruff, mypy and tests/test_import_graph.py.

Usage:  bash deploy/dev.sh faces            (rewrite the faces and imports of this repository)
        bash deploy/dev.sh faces --check    (change nothing; exit 1 when something would change:
                                             tests/test_faces.py runs this)
        python deploy/faces.py [REPO] [--check]   (REPO: default the repository holding this file)

Idempotent: run it again after merging branches that add modules, names or imports.

1. Faces. For every subpackage ``P.sub`` (a directory with ``__init__.py`` below planner/,
   fleet/ or daemon/) the ``__init__.py`` is (re)written as the subpackage's public face: its
   docstring is kept, then an explicit ``__all__`` of the subpackage's public names, imported
   under ``if TYPE_CHECKING:`` (for mypy and readers) and loaded on first use by a module
   ``__getattr__`` (PEP 562, as fleet/__init__.py does for MAVSDK). Every face is lazy, not only
   the heavy ones: importing any submodule runs its package's ``__init__`` first, so an eager
   face would load the whole subpackage on every internal import and make import circles at
   run time that the import graph cannot show.
   Public names of a module: its ``__all__`` when it has one (names it only re-exports are taken
   from the module that defines them), else its top-level classes, functions and assignments not
   starting with ``_`` (TypeVars, aliases ``S = MissionState`` and ``log`` excluded). Left out,
   and reported: a name defined by two modules of the subpackage (unless exactly one lists it in
   ``__all__``), and a name equal to a submodule's name (the package attribute of that name is
   the submodule once it is imported, so a face cannot carry it: ``from planner.mission.replan
   import replan`` stays as it is; tests/test_import_graph.py allows exactly this).
   An ``__init__.py`` holding code of its own (anything but a docstring, imports, ``__all__``
   and a face's ``_LAZY`` / ``__getattr__`` / ``__dir__``) is left alone and reported.
2. Imports. In planner/, fleet/, daemon/, tests/ and bench/, ``from P.sub.mod import N`` written
   outside the top-level package P becomes ``from P.sub import N`` when the face carries N.
   Private names, and module objects, are left (reported when outside tests/bench).
   ``from P.sub.mod import N`` where ``P.sub.mod`` no longer has N (moved by a split) is pointed at
   the module that defines N (inside P) or at the face (outside P).
3. ``ruff check --fix --select I001`` (import order) on the files it changed.
"""

from __future__ import annotations

import ast
import shutil
import subprocess
import sys
from dataclasses import dataclass, field
from pathlib import Path

PACKAGES = ("planner", "fleet", "daemon")
REWRITE_ROOTS = ("planner", "fleet", "daemon", "tests", "bench")
#: the first line of every face written (what a reader of a face is told)
MARK = "# The public face of {name}: written by deploy/faces.py (bash deploy/dev.sh faces);\n" \
       "# re-run it instead of editing what follows the docstring.\n"


def _ruff() -> str | None:
    """The ruff beside this interpreter (the project's venv), else the one on PATH."""
    here = Path(sys.executable).with_name("ruff")
    return str(here) if here.exists() else shutil.which("ruff")


@dataclass
class Module:
    name: str
    path: Path
    tree: ast.Module
    defs: set[str] = field(default_factory=set)
    imported: set[str] = field(default_factory=set)
    aliases: set[str] = field(default_factory=set)
    all_: list[str] | None = None
    is_pkg: bool = False


def _is_typevar(node: ast.AST) -> bool:
    v = getattr(node, "value", None)
    return (isinstance(v, ast.Call) and isinstance(v.func, ast.Name)
            and v.func.id in {"TypeVar", "ParamSpec", "TypeVarTuple"})


def load(root: Path) -> dict[str, Module]:
    mods: dict[str, Module] = {}
    for pkg in PACKAGES:
        for path in sorted((root / pkg).rglob("*.py")):
            parts = list(path.relative_to(root).with_suffix("").parts)
            is_pkg = parts[-1] == "__init__"
            if is_pkg:
                parts.pop()
            tree = ast.parse(path.read_text(encoding="utf-8"), str(path))
            m = Module(".".join(parts), path, tree, is_pkg=is_pkg)
            for n in tree.body:
                if isinstance(n, ast.FunctionDef | ast.AsyncFunctionDef | ast.ClassDef):
                    m.defs.add(n.name)
                elif isinstance(n, ast.Assign | ast.AnnAssign):
                    targets = n.targets if isinstance(n, ast.Assign) else [n.target]
                    for t in targets:
                        if isinstance(t, ast.Name):
                            if t.id == "__all__" and isinstance(n.value, ast.List | ast.Tuple):
                                m.all_ = [e.value for e in n.value.elts
                                          if isinstance(e, ast.Constant)
                                          and isinstance(e.value, str)]
                            elif _is_typevar(n):
                                pass
                            elif isinstance(n.value, ast.Name | ast.Attribute):
                                m.aliases.add(t.id)  # S = MissionState: another name's alias
                            else:
                                m.defs.add(t.id)
                        elif isinstance(t, ast.Tuple):
                            m.defs.update(e.id for e in t.elts if isinstance(e, ast.Name))
            for n in _module_level_imports(tree.body):
                for a in n.names:
                    m.imported.add(a.asname or a.name.split(".")[0])
            mods[m.name] = m
    return mods


def _module_level_imports(body: list[ast.stmt]) -> list[ast.Import | ast.ImportFrom]:
    """The imports at module level, also under a module-level ``if`` / ``try``."""
    out: list[ast.Import | ast.ImportFrom] = []
    for n in body:
        if isinstance(n, ast.Import | ast.ImportFrom):
            out.append(n)
        elif isinstance(n, ast.If):
            out += _module_level_imports(n.body) + _module_level_imports(n.orelse)
        elif isinstance(n, ast.Try):
            out += _module_level_imports(n.body)
            for h in n.handlers:
                out += _module_level_imports(h.body)
    return out


def subpackages(mods: dict[str, Module]) -> list[str]:
    return sorted(n for n, m in mods.items() if m.is_pkg and "." in n)


def children(mods: dict[str, Module], pkg: str) -> list[Module]:
    return [m for n, m in sorted(mods.items())
            if n.rpartition(".")[0] == pkg and not m.is_pkg]


def definer(mods: dict[str, Module], pkg: str, name: str) -> list[str]:
    """The modules of ``pkg`` (recursively) that define ``name``."""
    return [n for n, m in sorted(mods.items())
            if n.startswith(pkg + ".") and not m.is_pkg and name in m.defs]


def face_names(mods: dict[str, Module], pkg: str, report: list[str]) -> dict[str, str]:
    """name -> defining module, for the face of subpackage ``pkg``."""
    sub_names = {n.rpartition(".")[2] for n in mods if n.rpartition(".")[0] == pkg}
    offers: dict[str, list[tuple[str, bool]]] = {}  # name -> [(defining module, in __all__)]
    for m in children(mods, pkg):
        if m.all_ is not None:
            for x in m.all_:
                if x in m.defs or x in m.aliases:
                    offers.setdefault(x, []).append((m.name, True))
                else:  # a re-export: from the module of this subpackage that defines it
                    d = definer(mods, pkg, x)
                    if len(d) == 1:
                        offers.setdefault(x, []).append((d[0], True))
            for x in m.defs - set(m.all_):
                if not x.startswith("_") and x != "log":
                    offers.setdefault(x, []).append((m.name, False))
        else:
            for x in m.defs:
                if not x.startswith("_") and x != "log":
                    offers.setdefault(x, []).append((m.name, False))
    out: dict[str, str] = {}
    for x, offs in sorted(offers.items()):
        where = sorted({o for o, _ in offs})
        listed = sorted({o for o, a in offs if a})
        if x in sub_names:
            report.append(f"{pkg}: {x!r} is also a submodule's name; not on the face")
            continue
        if len(where) == 1:
            out[x] = where[0]
        elif len(listed) == 1:
            out[x] = listed[0]
        else:
            report.append(f"{pkg}: {x!r} is defined in {', '.join(where)}; not on the face")
    return out


def _face_body_ok(m: Module) -> bool:
    """True when the __init__ holds nothing but a docstring, imports, __all__ and a face."""
    for i, n in enumerate(m.tree.body):
        if i == 0 and isinstance(n, ast.Expr) and isinstance(n.value, ast.Constant):
            continue
        if isinstance(n, ast.Import | ast.ImportFrom):
            continue
        if isinstance(n, ast.If) and ast.unparse(n.test) == "TYPE_CHECKING":
            continue
        if isinstance(n, ast.Assign | ast.AnnAssign):
            t = n.targets[0] if isinstance(n, ast.Assign) else n.target
            if isinstance(t, ast.Name) and t.id in {"__all__", "_LAZY"}:
                continue
        if isinstance(n, ast.FunctionDef) and n.name in {"__getattr__", "__dir__"}:
            continue
        return False
    return True


def _isort_key(name: str) -> tuple[int, str]:
    """ruff's isort order (order-by-type): CONSTANTS, then Classes, then functions."""
    if name.isupper() and len(name) > 1:
        return 0, name.lower()
    return (1 if name[:1].isupper() else 2), name.lower()


def _all_key(name: str) -> tuple[int, str]:
    """ruff's RUF022 order of ``__all__``: the same groups, case-sensitive within them."""
    return _isort_key(name)[0], name


def render_face(pkg: str, doc: str | None, names: dict[str, str]) -> str:
    out = []
    if doc is not None:
        out.append(f'"""{doc}"""\n\n')
    else:
        out.append(f'"""The public face of {pkg}."""\n\n')
    out.append(MARK.format(name=pkg))
    out.append("from __future__ import annotations\n\n")
    by_mod: dict[str, list[str]] = {}
    for x, mod in names.items():
        by_mod.setdefault(mod, []).append(x)
    if not names:
        out.append("__all__: list[str] = []\n")
        return "".join(out)
    out.append("from typing import TYPE_CHECKING, Any\n\nif TYPE_CHECKING:\n")
    for mod in sorted(by_mod):
        xs = sorted(by_mod[mod], key=_isort_key)
        line = f"    from {mod} import {', '.join(xs)}\n"
        if len(line) <= 101:
            out.append(line)
        else:
            out.append(f"    from {mod} import (\n")
            out.extend(f"        {x},\n" for x in xs)
            out.append("    )\n")
    out.append("\n__all__ = [\n")
    out.extend(f'    "{x}",\n' for x in sorted(names, key=_all_key))
    out.append("]\n\n")
    out.append("_LAZY = {\n")
    out.extend(f'    "{x}": "{names[x]}",\n' for x in sorted(names, key=_all_key))
    out.append("}\n\n\n")
    out.append(
        "def __getattr__(name: str) -> Any:\n"
        "    if name in _LAZY:\n"
        "        import importlib\n\n"
        "        value = getattr(importlib.import_module(_LAZY[name]), name)\n"
        "        globals()[name] = value\n"
        "        return value\n"
        "    raise AttributeError(f\"module {__name__!r} has no attribute {name!r}\")\n\n\n"
        "def __dir__() -> list[str]:\n"
        "    return sorted({*globals(), *__all__})\n")
    return "".join(out)


def write_faces(root: Path, mods: dict[str, Module], report: list[str],
                check: bool) -> tuple[dict[str, dict[str, str]], list[Path]]:
    faces: dict[str, dict[str, str]] = {}
    changed: list[Path] = []
    for pkg in subpackages(mods):
        m = mods[pkg]
        if not _face_body_ok(m):
            report.append(f"{pkg}: __init__.py holds code of its own; left as it is")
            continue
        src = m.path.read_text(encoding="utf-8")
        if "kept narrow by hand" in src:  # a hand-kept face: read its _LAZY, do not rewrite it
            lazy: dict[str, str] = {}
            for node in m.tree.body:
                if (isinstance(node, ast.Assign) and isinstance(node.value, ast.Dict)
                        and any(isinstance(t, ast.Name) and t.id == "_LAZY" for t in node.targets)):
                    lazy = {ast.literal_eval(k): ast.literal_eval(v)
                            for k, v in zip(node.value.keys, node.value.values, strict=True)
                            if k is not None}
            faces[pkg] = lazy
            report.append(f"{pkg}: face kept by hand; read, not rewritten")
            continue
        names = face_names(mods, pkg, report)
        faces[pkg] = names
        doc = ast.get_docstring(m.tree, clean=False)
        text = render_face(pkg, doc, names)
        if m.path.read_text(encoding="utf-8") != text:
            changed.append(m.path)
            if not check:
                m.path.write_text(text, encoding="utf-8")
    return faces, changed


def _provides(mods: dict[str, Module], mod: str, name: str) -> bool:
    m = mods[mod]
    return (name in m.defs or name in m.imported or name in m.aliases
            or (m.all_ is not None and name in m.all_) or f"{mod}.{name}" in mods)


def rewrite_imports(root: Path, mods: dict[str, Module], faces: dict[str, dict[str, str]],
                    report: list[str], check: bool) -> list[Path]:
    changed: list[Path] = []
    for top in REWRITE_ROOTS:
        for path in sorted((root / top).rglob("*.py")):
            text = path.read_text(encoding="utf-8")
            if not any(f"{p}." in text for p in PACKAGES):
                continue
            rel = path.relative_to(root)
            my_top = rel.parts[0]
            is_face = path.name == "__init__.py" and len(rel.parts) == 3
            tree = ast.parse(text, str(path))
            lines = text.splitlines(keepends=True)
            edits: list[tuple[ast.ImportFrom, list[tuple[str, list[ast.alias]]]]] = []
            for n in ast.walk(tree):
                if not (isinstance(n, ast.ImportFrom) and n.level == 0 and n.module in mods):
                    continue
                mod = n.module
                ptop = mod.split(".")[0]
                if is_face and mod.startswith(".".join(rel.parts[:2]) + "."):
                    continue
                groups: dict[str, list[ast.alias]] = {}
                for a in n.names:
                    target = mod
                    provided = _provides(mods, mod, a.name)
                    cross = my_top != ptop
                    if not provided:  # a stale import: the name moved
                        d = [x for x in mods if not mods[x].is_pkg and a.name in mods[x].defs
                             and x.split(".")[0] == ptop]
                        if len(d) == 1:
                            target = d[0]
                        else:
                            report.append(f"{rel}:{n.lineno}: {mod} has no {a.name!r}")
                    if cross and len(target.split(".")) >= 3 and not mods[target].is_pkg:
                        face = target.rpartition(".")[0]
                        if faces.get(face, {}).get(a.name) is not None:
                            target = face
                        elif a.name != target.rpartition(".")[2] and my_top in PACKAGES:
                            report.append(f"{rel}:{n.lineno}: {target}.{a.name} is not on the "
                                          f"face of {face}")
                    groups.setdefault(target, []).append(a)
                if list(groups) != [mod]:
                    edits.append((n, list(groups.items())))
            if not edits:
                continue
            for n, new_groups in sorted(edits, key=lambda e: -e[0].lineno):
                ind = " " * n.col_offset
                end_lineno = n.end_lineno if n.end_lineno is not None else n.lineno
                last = lines[end_lineno - 1]
                com = "  " + last[last.index("#"):].rstrip("\n") if "#" in last else ""
                rep: list[str] = []
                for target, aliases in new_groups:
                    names = ", ".join(a.name + (f" as {a.asname}" if a.asname else "")
                                      for a in aliases)
                    rep.append(f"{ind}from {target} import {names}{com}\n")
                    com = ""
                lines[n.lineno - 1:end_lineno] = rep
            changed.append(path)
            if not check:
                path.write_text("".join(lines), encoding="utf-8")
    return changed


def main(argv: list[str]) -> int:
    check = "--check" in argv
    args = [a for a in argv if not a.startswith("--")]
    root = Path(args[0]).resolve() if args else Path(__file__).resolve().parents[1]
    report: list[str] = []
    mods = load(root)
    faces, changed = write_faces(root, mods, report, check)
    if not check:
        mods = load(root)
    changed += rewrite_imports(root, mods, faces, report, check)
    ruff = _ruff()
    if changed and not check:
        if ruff is None:
            report.append("ruff not found: the import order of the changed files is not fixed")
        else:
            subprocess.run([ruff, "check", "-q", "--fix", "--select", "I001",
                            *map(str, changed)], cwd=root, check=False)
    for r in sorted(set(report)):
        print("note:", r)
    print(f"{'would change' if check else 'changed'} {len(changed)} files")
    for p in changed:
        print("  ", p.relative_to(root))
    return 1 if check and changed else 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
