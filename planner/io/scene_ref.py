"""Where a plan's mesh file is: the ``scene`` entry of a plan file (planner.io.planfile).

Written (``scene_entry``): ``path`` relative to the plan file's directory ('/' separators),
``path_base`` "plan_file", and ``path_at_writing``, the absolute path when the file was written
(used when the plan is copied alone, e.g. into a mission directory). Without a plan file to be
relative to (a plan serialised in memory) ``path`` is absolute and ``path_base`` is absent.

Read (``scene_candidates``): the places tried, in order, are the path relative to the plan
file's directory, then ``path_at_writing``. A file without ``path_base`` (written before it
existed) holds the path as it was given to the planner: an absolute path is used as it is, a
relative one is tried from the current directory, then from the plan file's directory. The first
existing file is the plan's mesh; when none exists, every place tried is named in the error
(``planner.yardstick.evaluate.scene_of_plan``). The sha256 is checked after loading, whatever the
place.
"""

from __future__ import annotations

import os
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from planner.errors import PlanFileError

PATH_BASE = "plan_file"


def scene_entry(scene_path: str, plan_file: str | None) -> dict[str, Any]:
    """The path fields of a plan file's ``scene`` entry for a mesh at ``scene_path`` (absolute,
    or relative to the current directory), the plan being written to ``plan_file`` (None: no
    file, the path is written absolute)."""
    mesh = Path(scene_path).resolve()
    if plan_file is None:
        return {"path": str(mesh)}
    base = Path(plan_file).resolve().parent
    try:
        rel = Path(os.path.relpath(mesh, base)).as_posix()
    except ValueError:  # another drive: no relative path exists
        return {"path": str(mesh)}
    return {"path": rel, "path_base": PATH_BASE, "path_at_writing": str(mesh)}


def scene_candidates(path: str, path_base: str | None, path_at_writing: str | None,
                     plan_file: str | None) -> list[str]:
    """Every place to look for the mesh, in order (see the module docstring); duplicates
    removed. plan_file None: the plan was not read from a file."""
    here = Path(plan_file).resolve().parent if plan_file is not None else None
    out: list[Path] = []
    p = Path(path)
    if path_base == PATH_BASE:
        if p.is_absolute():
            out.append(p)
        elif here is not None:
            out.append(here / p)
        if path_at_writing:
            out.append(Path(path_at_writing))
        if not out:
            out.append(Path.cwd() / p)
    elif p.is_absolute():
        out.append(p)
    else:
        out.append(Path.cwd() / p)
        if here is not None:
            out.append(here / p)
    seen: list[str] = []
    for c in out:
        s = os.path.normpath(str(c))
        if s not in seen:
            seen.append(s)
    return seen


def first_existing(candidates: list[str]) -> str | None:
    """The first candidate that is a file, None when none is."""
    return next((c for c in candidates if Path(c).is_file()), None)


def locate(scene: dict[str, Any], plan_file: str | None) -> tuple[str | None, tuple[str, ...]]:
    """(the mesh path to use, every place tried) for a validated ``scene`` entry of a plan read
    from plan_file (None: not from a file); (None, ()) for a built-in scene. When no place holds
    a file the first place tried is returned."""
    if scene["path"] is None:
        return None, ()
    looked = tuple(scene_candidates(scene["path"], scene.get("path_base"),
                                    scene.get("path_at_writing"), plan_file))
    return first_existing(list(looked)) or looked[0], looked


def recorded_file_to_enu(params: Any, where: str) -> NDArray[np.float64] | None:
    """The (4, 4) ``params.derived.scene_file_to_enu`` of a plan, None when not recorded;
    PlanFileError(where, reason) when it is not 4 x 4 finite numbers."""
    derived = params.get("derived") if isinstance(params, dict) else None
    m = derived.get("scene_file_to_enu") if isinstance(derived, dict) else None
    if m is None:
        return None
    try:
        a = np.asarray(m, dtype=np.float64)
    except (TypeError, ValueError):
        a = np.zeros(0)
    if a.shape != (4, 4) or not np.all(np.isfinite(a)):
        raise PlanFileError(where, "params.derived.scene_file_to_enu: expected 4 x 4 finite "
                                   "numbers")
    return a
