"""A plan made from a user mesh reloads its scene in the same frame (shifted ground, offset)."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from planner.io import Plan, plan_params_dict
from planner.params import GeoOrigin, PlannerParams
from planner.scene import build_scene, load_scene
from planner.yardstick import scene_of_plan, scene_reload_args


def test_reload_of_shifted_mesh_matches(tmp_path: Path) -> None:
    demo = build_scene("demo")
    mesh = demo.mesh.copy()
    mesh.apply_translation([0.0, 0.0, 50.0])  # the file's ground is at z = 50
    path = tmp_path / "proxy.ply"
    mesh.export(path)
    origin = GeoOrigin(lat=47.0, lon=8.0, alt=400.0)
    scene = load_scene(path, origin, 50.0)
    assert abs(scene.ground_z_m) < 1e-6
    params = PlannerParams()
    plan = Plan(origin=scene.origin, scene_path=str(path), scene_sha256=scene.sha256,
                params=plan_params_dict(params, **scene_reload_args(scene)), vehicles=[],
                metrics={}, scene_name=scene.name)
    again = scene_of_plan(plan, params)
    assert again.sha256 == scene.sha256
    assert again.origin == scene.origin
    assert np.allclose(again.mesh.bounds, scene.mesh.bounds)
