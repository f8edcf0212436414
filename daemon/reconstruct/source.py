"""What to reconstruct: a plan file (its planned captures) or a mission directory (the flown
captures of its ``captures.csv``, scene from its ``plan.json``), or a scene given explicitly."""

from __future__ import annotations

from pathlib import Path

from daemon.reconstruct.errors import ReconstructError
from daemon.reconstruct.views import View, views_from_manifest, views_from_plan
from planner.errors import PlannerError
from planner.io import Plan, read_plan
from planner.params import CameraParams
from planner.scene import Scene


def load_source(path: str | Path, scene_spec: str | None = None) -> tuple[Scene, list[View],
                                                                          CameraParams, str]:
    """(scene, views, camera, kind) of a plan file or mission directory; ``kind`` is "plan" or
    "mission". ``scene_spec`` (a built-in name or a mesh path) replaces the plan's scene."""
    from planner.scene import resolve_scene
    from planner.yardstick import scene_of_plan

    p = Path(path)
    plan: Plan | None = None
    if p.is_dir():
        manifest = p / "captures.csv"
        if not manifest.is_file():
            raise ReconstructError(f"{p} is not a mission directory (no captures.csv)")
        views = views_from_manifest(manifest)
        kind = "mission"
        if (p / "plan.json").is_file():
            plan = read_plan(p / "plan.json")
    elif p.is_file():
        plan = read_plan(p)
        views = views_from_plan(plan)
        kind = "plan"
    else:
        raise ReconstructError(f"{p}: no such plan file or mission directory")
    if scene_spec is not None:
        scene = resolve_scene(scene_spec)
    elif plan is not None:
        try:
            scene = scene_of_plan(plan, plan.planner_params())
        except PlannerError as e:
            raise ReconstructError(f"the plan's scene: {e}") from e
    else:
        raise ReconstructError(f"{p}: no plan.json to take the scene from; give --scene")
    camera = plan.planner_params().camera if plan is not None else CameraParams()
    return scene, views, camera, kind
