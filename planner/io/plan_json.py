"""Reading, validating and writing plan files (the format: planner.io.planfile): ``read_plan``,
``plan_from_dict``, ``write_plan`` (atomic, validated before anything is written) and
``plan_to_json`` (deterministic bytes).
"""

from __future__ import annotations

import errno
import json
import math
import os
import re
from pathlib import Path
from typing import Any

import numpy as np
from pydantic import ValidationError

from planner import atomic
from planner.arrays import FloatArray
from planner.errors import PlanFileError
from planner.io.planfile import SCHEMA, Capture, Plan, VehiclePlan, _one_line
from planner.io.sortie_file import sorties_from_dict
from planner.mission.completion import completion_from_dict
from planner.params import GeoOrigin
from planner.traj.polynomials import deriv_coeffs, polyval
from planner.traj.trajectory import PiecewiseQuintic

_ID_RE = re.compile(r"^[A-Za-z0-9_-]{1,32}$")


_TOL_T_S = 1e-6


_TOL_CONT = (1e-3, 1e-3, 1e-2)  # position m, velocity m/s, acceleration m/s^2 at junctions


_TOL_CAPTURE_M = 0.5


def _num(v: Any, where: str) -> float:
    if isinstance(v, bool) or not isinstance(v, int | float) or not math.isfinite(v):
        raise ValueError(f"{where}: expected a finite number, got {v!r}")
    return float(v)


def _vec(v: Any, where: str) -> FloatArray:
    if not isinstance(v, list) or len(v) != 3:
        raise ValueError(f"{where}: expected [x, y, z]")
    return np.array([_num(x, f"{where}[{i}]") for i, x in enumerate(v)])


def _obj(v: Any, where: str, keys: tuple[str, ...]) -> dict[str, Any]:
    if not isinstance(v, dict):
        raise ValueError(f"{where}: expected an object")
    missing = [k for k in keys if k not in v]
    if missing:
        raise ValueError(f"{where}: missing {', '.join(repr(k) for k in missing)}")
    return v


def _check_continuity(tr: PiecewiseQuintic, where: str) -> None:
    if abs(tr.start_s) > _TOL_T_S:
        raise ValueError(f"{where}: segments must start at t = 0, first t0 is {tr.start_s}")
    if tr.n_segments < 2:
        return
    C, T = tr.coeffs, tr.T_s
    for k, tol in enumerate(_TOL_CONT):
        end = polyval(deriv_coeffs(C[:-1], k), T[:-1, None])  # (m-1, 4)
        start = deriv_coeffs(C[1:], k)[..., 0]
        jump = np.abs(end - start)[:, :3] if k else np.abs(end - start)
        if np.max(jump) > tol:
            i = int(np.argmax(np.max(jump, axis=1)))
            what = ("position/yaw", "velocity", "acceleration")[k]
            raise ValueError(f"{where}: {what} jumps by {float(np.max(jump)):.4g} between "
                             f"segments {i} and {i + 1}")


def _vehicle_from(v: Any, where: str) -> VehiclePlan:
    v = _obj(v, where, ("id", "launch", "trajectory", "captures"))
    vid = v["id"]
    if not isinstance(vid, str) or not _ID_RE.match(vid):
        raise ValueError(f"{where}.id: expected 1-32 letters, digits, '_' or '-', got {vid!r}")
    launch = _vec(v["launch"], f"{where}.launch")
    try:
        tr = PiecewiseQuintic.from_dict(v["trajectory"])
    except ValueError as e:
        raise ValueError(f"{where}.trajectory: {str(e).removeprefix('trajectory: ')}") from None
    _check_continuity(tr, f"{where}.trajectory")
    caps = v["captures"]
    if not isinstance(caps, list):
        raise ValueError(f"{where}.captures: expected a list")
    out = []
    for i, c in enumerate(caps):
        w = f"{where}.captures[{i}]"
        c = _obj(c, w, ("t", "position", "yaw", "gimbal_pitch"))
        cap = Capture(_num(c["t"], f"{w}.t"), _vec(c["position"], f"{w}.position"),
                      _num(c["yaw"], f"{w}.yaw"), _num(c["gimbal_pitch"], f"{w}.gimbal_pitch"))
        if not -_TOL_T_S <= cap.t_s <= tr.duration_s + _TOL_T_S:
            raise ValueError(f"{w}.t: {cap.t_s} is outside the trajectory [0, {tr.duration_s}]")
        off = float(np.linalg.norm(tr.position(cap.t_s) - cap.pos_enu))
        if off > _TOL_CAPTURE_M:
            raise ValueError(f"{w}.position: {off:.3f} m away from the trajectory at t")
        if not -math.pi / 2 - 1e-9 <= cap.gimbal_pitch_rad <= math.pi / 2:
            raise ValueError(f"{w}.gimbal_pitch: {cap.gimbal_pitch_rad} outside [-pi/2, pi/2]")
        out.append(cap)
    return VehiclePlan(vid, launch, tr, out)


def plan_from_dict(d: Any, path: str = "<plan>") -> Plan:
    """Validate a decoded plan file and build the Plan; PlanFileError(path, reason) on error."""
    try:
        d = _obj(d, "plan", ("schema", "frame", "scene", "params", "vehicles", "metrics"))
        if d["schema"] != SCHEMA:
            raise ValueError(f"schema: expected {SCHEMA!r}, got {d['schema']!r}")
        fr = _obj(d["frame"], "frame", ("type", "origin"))
        if fr["type"] != "ENU":
            raise ValueError(f"frame.type: expected 'ENU', got {fr['type']!r}")
        o = _obj(fr["origin"], "frame.origin", ("lat", "lon", "alt"))
        try:
            origin = GeoOrigin(lat=_num(o["lat"], "frame.origin.lat"),
                               lon=_num(o["lon"], "frame.origin.lon"),
                               alt=_num(o["alt"], "frame.origin.alt"))
        except ValidationError as e:
            raise ValueError(f"frame.origin: {_one_line(e)}") from None
        sc = _obj(d["scene"], "scene", ("path", "sha256"))
        if sc["path"] is not None and not isinstance(sc["path"], str):
            raise ValueError("scene.path: expected a string or null")
        if not isinstance(sc["sha256"], str):
            raise ValueError("scene.sha256: expected a string")
        for key in ("name", "path_base", "path_at_writing"):
            if not isinstance(sc.get(key, ""), str):
                raise ValueError(f"scene.{key}: expected a string")
        name = sc.get("name", "")
        for key in ("params", "metrics"):
            if not isinstance(d[key], dict):
                raise ValueError(f"{key}: expected an object")
        vs = d["vehicles"]
        if not isinstance(vs, list) or not vs:
            raise ValueError("vehicles: expected a non-empty list")
        vehicles = [_vehicle_from(v, f"vehicles[{i}]") for i, v in enumerate(vs)]
        ids = [v.id for v in vehicles]
        dup = sorted({i for i in ids if ids.count(i) > 1})
        if dup:
            raise ValueError(f"vehicles: duplicate id {dup}")
        completion = completion_from_dict(d["completion"]) if "completion" in d else None
        sorties = None
        if "sorties" in d:
            sorties = sorties_from_dict(d["sorties"], {v.id: [float(x) for x in v.launch_enu]
                                                       for v in vehicles}, _vehicle_from)
    except ValueError as e:
        raise PlanFileError(path, str(e)) from None
    plan_file = path if path != "<plan>" else None
    from planner.io.scene_ref import locate

    scene_path, looked = locate(sc, plan_file)
    return Plan(origin, scene_path, sc["sha256"], d["params"], vehicles, d["metrics"], name,
                plan_file, completion, looked, sorties)


def _json_default(o: Any) -> Any:
    if isinstance(o, np.ndarray):
        return o.tolist()
    if isinstance(o, np.generic):
        return o.item()
    if isinstance(o, Path):
        return str(o)
    raise TypeError(f"not JSON serialisable: {type(o).__name__}")


def plan_to_json(plan: Plan, where: str | None = None, plan_file: str | None = None) -> str:
    """Serialise and validate (raises PlanFileError on NaN, bad types or an invalid plan).
    plan_file: the file the text is for (the mesh path is stored relative to it)."""
    where = where or plan.path or "<plan>"
    try:
        text = json.dumps(plan.to_dict(plan_file), indent=1, allow_nan=False, default=_json_default)
    except (TypeError, ValueError) as e:
        raise PlanFileError(where, f"cannot serialise: {e}") from None
    plan_from_dict(json.loads(text), where)
    return text + "\n"


def os_reason(e: OSError) -> str:
    """An OSError as a reason naming it: ENOSPC (disk full) and EDQUOT (quota) by name."""
    if e.errno in (errno.ENOSPC, errno.EDQUOT):
        name = errno.errorcode[e.errno]
        return f"disk full ({name}: {e.strerror or os.strerror(e.errno)})"
    return str(e.strerror or e)


def write_plan(plan: Plan, path: str | os.PathLike[str]) -> Path:
    """Validate, then write atomically. On any error the existing file is left untouched."""
    p = Path(path)
    text = plan_to_json(plan, str(p), plan_file=str(p))
    parent = p.parent if str(p.parent) else Path(".")
    if not parent.is_dir():
        raise PlanFileError(str(p), f"directory {parent} does not exist")
    try:
        atomic.write_text(p, text)  # a replaced plan keeps its mode; a new one 0666 - umask
    except OSError as e:
        raise PlanFileError(str(p), f"cannot write: {os_reason(e)}; nothing was written"
                            ) from None
    return p


def _reject_constant(name: str) -> Any:
    raise ValueError(f"{name} is not allowed (numbers must be finite)")


def read_plan(path: str | os.PathLike[str]) -> Plan:
    """Read and validate a plan file; PlanFileError(path, reason) for every problem."""
    p = str(path)
    try:
        text = Path(p).read_text(encoding="utf-8")
    except FileNotFoundError:
        raise PlanFileError(p, "no such file") from None
    except IsADirectoryError:
        raise PlanFileError(p, "is a directory, not a plan file") from None
    except UnicodeDecodeError:
        raise PlanFileError(p, "not a text (UTF-8) file") from None
    except OSError as e:
        raise PlanFileError(p, f"cannot read: {e.strerror or e}") from None
    try:
        d = json.loads(text, parse_constant=_reject_constant)
    except json.JSONDecodeError as e:
        raise PlanFileError(p, f"not valid JSON (line {e.lineno}, column {e.colno}: {e.msg})"
                            ) from None
    except ValueError as e:
        raise PlanFileError(p, f"not valid JSON: {e}") from None
    return plan_from_dict(d, p)


__all__ = ["os_reason", "plan_from_dict", "plan_to_json", "read_plan", "write_plan"]
