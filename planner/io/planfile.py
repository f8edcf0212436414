"""The plan file: the contract between the planner, the fleet, the daemon and outside tools.

Format (JSON, schema "reconfleet.plan/1", issue 3)::

    {"schema": "reconfleet.plan/1",
     "frame": {"type": "ENU", "origin": {"lat": .., "lon": .., "alt": ..}},
     "scene": {"path": str | null, "path_base": "plan_file", "path_at_writing": str,
               "sha256": str, "name": str},
     "params": {...PlannerParams.model_dump(), "derived": {"d_max_m": .., ...}},
     "vehicles": [{"id": "uav1", "launch": [x, y, z],
                   "trajectory": {"segments": [{"t0", "T", "x": [c0..c5], "y", "z", "yaw"}]},
                   "captures": [{"t", "position": [x, y, z], "yaw", "gimbal_pitch"}]}],
     "metrics": {...},
     "completion": {"complete": bool, "coverage": 0..1, "target": 0..1, "reason": str},
     "sorties": [{"index": 1, "plan_span_s": [..], "energy_wh": {..}, "wait_s": ..,
                  "vehicles": [{"id", "trajectory", "captures"}]}]}

``sorties`` (optional, planner.io.sortie_file): a mission longer than a battery, split into flights
that each start and end at rest at the start points; the fleet flies them in order, ``vehicles``
stays the mission as planned. A file without it reads as one sortie (``Plan.sortie_plans()``).

``scene``: ``path`` null for a built-in scene (named by ``name``), else the mesh file relative to
the plan file's directory (``path_base`` "plan_file"; ``path_at_writing`` is tried next; older
files: the path as given), a missing mesh naming every place tried (planner.io.scene_ref);
``sha256`` of the mesh file's bytes, checked on loading.

Mesh file to plan frame (``params.derived``, for outside tools: put the mesh and the plan in one
frame without redoing planner.scene.mesh_io's rules): ``scene_file_to_enu`` is the 4 x 4 row-major
homogeneous matrix M with [e, n, u, 1] = M @ [x, y, z, 1] for a vertex (x, y, z) of the mesh
file (glTF: world coordinates, y-up, after its node transforms): M = [[R, -d], [0, 1]], R the
identity or the glTF y-up to z-up rotation (x, y, z) -> (x, -z, y), d = ``scene_offset_enu_m``
(3,) subtracted after it (the recentring offset in x, y and the ground shift in z, zeros when
the mesh was not moved). ``scene_ground_z_m`` is the ground height in
the plan's ENU frame (the planner measures heights from it), ``frame.origin`` the geodetic
position of ENU (0, 0, 0). ``scene_load_origin`` / ``scene_load_ground_z_m`` are the loader's
arguments (planner.yardstick.evaluate.scene_of_plan reloads the mesh with them). Built-in scenes
record the
identity. ``Plan.scene_file_to_enu()`` reads M.

``completion`` (optional; files written before it existed have none) says whether the planner
reached its coverage target: ``complete`` False marks a plan cut short (a work or time budget,
no progress, max_rounds: ``reason`` is the stop reason), which ``fly`` and the daemon's
``start`` refuse unless the operator accepts it explicitly (planner.mission.flyable). For an older
file
``Plan.completion_status()`` derives it from the planner's metrics (coverage, stop_reason).

Positions are metres east, north, up from the origin; a coordinate at mission time t = t0 + tau
(0 <= tau <= T) is sum(c_i tau^i); segments are contiguous from t = 0 for every vehicle; yaw is
the heading in radians clockwise from north (unwrapped); gimbal_pitch in radians, negative down.

Validation (``read_plan`` and, before anything is written, ``write_plan``): JSON without NaN or
Infinity, the schema string, the frame, every field's type, 6 coefficients per row, T > 0,
segments contiguous from t = 0 (1e-6 s), the trajectory continuous at every junction (position
1e-3 m, velocity 1e-3 m/s, acceleration 1e-2 m/s^2: flyable plans are C2), unique vehicle ids,
captures within the trajectory's time and within 0.5 m of its position at their time, gimbal
pitch within [-pi/2, pi/2]. Every problem raises ``PlanFileError(path, reason)`` naming the file
and the field. Writing is atomic (temporary file in the same directory, fsync, os.replace, fsync
of the directory): a reader sees the old file or the new one, never a partial one, and an error
leaves the old file untouched. Output is deterministic (no timestamps): same plan, same bytes.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

from pydantic import ValidationError

from planner.arrays import FloatArray
from planner.errors import PlanFileError
from planner.io.sortie_file import Sortie
from planner.mission.completion import Completion
from planner.params import GeoOrigin, PlannerParams
from planner.traj.trajectory import PiecewiseQuintic

SCHEMA = "reconfleet.plan/1"


@dataclass
class Capture:
    """One planned photo: mission time, camera position (3,) ENU m, heading, gimbal pitch."""

    t_s: float
    pos_enu: FloatArray
    yaw_rad: float
    gimbal_pitch_rad: float

    def to_dict(self) -> dict[str, Any]:
        return {"t": float(self.t_s), "position": [float(v) for v in self.pos_enu],
                "yaw": float(self.yaw_rad), "gimbal_pitch": float(self.gimbal_pitch_rad)}


@dataclass
class VehiclePlan:
    """One vehicle's part of the plan. launch_enu (3,) metres ENU, on the ground."""

    id: str
    launch_enu: FloatArray
    trajectory: PiecewiseQuintic
    captures: list[Capture] = field(default_factory=list)

    def to_dict(self) -> dict[str, Any]:
        return {"id": self.id, "launch": [float(v) for v in self.launch_enu],
                "trajectory": self.trajectory.to_dict(),
                "captures": [c.to_dict() for c in self.captures]}


@dataclass
class Plan:
    """A whole mission plan. ``path`` is the file it was read from (not serialised);
    ``completion`` None: no record (a file written before the record existed).
    ``scene_path``: the mesh file as usable from here (read from a file: the first place found,
    else the first place tried); ``scene_looked``: every place tried when the plan was read
    (planner.io.scene_ref)."""

    origin: GeoOrigin
    scene_path: str | None
    scene_sha256: str
    params: dict[str, Any]
    vehicles: list[VehiclePlan]
    metrics: dict[str, Any] = field(default_factory=dict)
    scene_name: str = ""
    path: str | None = None
    completion: Completion | None = None
    scene_looked: tuple[str, ...] = ()
    sorties: list[Sortie] | None = None

    def sortie_plans(self) -> list[Plan]:
        """What the fleet flies, in order: one Plan per sortie (its vehicles' sortie
        trajectories, ``sorties`` None), or ``[self]`` for a plan without sorties."""
        if not self.sorties:
            return [self]
        from dataclasses import replace

        return [replace(self, vehicles=list(s.vehicles), sorties=None) for s in self.sorties]

    @property
    def max_time_s(self) -> float:
        return max((v.trajectory.duration_s for v in self.vehicles), default=0.0)

    def vehicle(self, vehicle_id: str) -> VehiclePlan:
        for v in self.vehicles:
            if v.id == vehicle_id:
                return v
        raise KeyError(vehicle_id)

    def completion_status(self) -> Completion | None:
        """The completion record, or for an older file one derived from the planner's metrics
        (coverage and stop_reason against the recorded target); None when nothing says."""
        if self.completion is not None:
            return self.completion
        m = self.metrics
        cov, why = m.get("coverage"), m.get("stop_reason")
        if isinstance(cov, int | float) and not isinstance(cov, bool) and isinstance(why, str):
            recon = self.params.get("recon") if isinstance(self.params, dict) else None
            target = recon.get("target_fraction") if isinstance(recon, dict) else None
            if isinstance(target, int | float) and not isinstance(target, bool):
                return Completion.of(float(cov), float(target), why)
        return None

    def planner_params(self) -> PlannerParams:
        """The PlannerParams the plan was made with (``params`` minus ``derived``)."""
        raw = {k: v for k, v in self.params.items() if k != "derived"}
        try:
            return PlannerParams.model_validate(raw)
        except ValidationError as e:
            raise PlanFileError(self.path or "<plan>", f"params: {_one_line(e)}") from e

    def scene_file_to_enu(self) -> FloatArray | None:
        """(4, 4) homogeneous transform from the mesh file's coordinates to the plan's ENU
        frame (``params.derived.scene_file_to_enu``), None when the file does not record it."""
        from planner.io.scene_ref import recorded_file_to_enu

        return recorded_file_to_enu(self.params, self.path or "<plan>")

    def to_dict(self, plan_file: str | None = None) -> dict[str, Any]:
        """The plan file's content; plan_file: where it is written (the mesh path is stored
        relative to it, planner.io.scene_ref), None: the mesh path is written absolute."""
        from planner.io.scene_ref import scene_entry

        where = {"path": None} if self.scene_path is None else scene_entry(self.scene_path,
                                                                             plan_file)
        out = {
            "schema": SCHEMA,
            "frame": {"type": "ENU", "origin": {"lat": self.origin.lat, "lon": self.origin.lon,
                                                "alt": self.origin.alt}},
            "scene": {**where, "sha256": self.scene_sha256, "name": self.scene_name},
            "params": self.params,
            "vehicles": [v.to_dict() for v in self.vehicles],
            "metrics": self.metrics,
        }
        if self.completion is not None:
            out["completion"] = self.completion.to_dict()
        if self.sorties:
            out["sorties"] = [s.to_dict() for s in self.sorties]
        return out


def plan_params_dict(params: PlannerParams, **derived: Any) -> dict[str, Any]:
    """params for a plan file: every PlannerParams field plus ``derived`` figures (d_max_m,
    d_safe_m, d_clear_m and whatever the caller adds, e.g. d_ext_m, r_neib_m, j_ref)."""
    out: dict[str, Any] = params.model_dump(mode="json")
    out["derived"] = {"d_max_m": params.camera.d_max_m, "d_safe_m": params.safety.d_safe_m,
                      "d_clear_m": params.safety.d_clear_m, **derived}
    return out


# ----------------------------------------------------------------------------- validation

def _one_line(e: ValidationError) -> str:
    err = e.errors()[0]
    loc = ".".join(str(x) for x in err["loc"])
    return f"{loc}: {err['msg']}" if loc else str(err["msg"])


# ----------------------------------------------------------------------------- files


def capture_at(traj: PiecewiseQuintic, t_s: float, gimbal_pitch_rad: float,
               yaw_rad: float | None = None) -> Capture:
    """A Capture on the trajectory at t_s (position from the trajectory, yaw from it unless
    given)."""
    y = float(traj.yaw(t_s)) if yaw_rad is None else float(yaw_rad)
    return Capture(float(t_s), traj.position(t_s), y, float(gimbal_pitch_rad))

