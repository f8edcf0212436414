"""Where the vehicles take off: the launch points of a plan, from the config, the scene's
defaults or the built-in scene's rule (planner.scene.builtin)."""

from __future__ import annotations

import numpy as np

from planner.arrays import FloatArray
from planner.errors import SceneError
from planner.scene.scene import Scene


def launch_points(scene: Scene, n_uavs: int, launch_enu: FloatArray | None) -> FloatArray:
    """(n, 3) launch points: given, the scene's defaults, or the built-in scene's rule."""
    if launch_enu is not None:
        pts = np.asarray(launch_enu, dtype=np.float64)
    elif scene.default_launch_enu_m is not None and len(scene.default_launch_enu_m) >= n_uavs:
        pts = np.asarray(scene.default_launch_enu_m)[:n_uavs]
    else:
        from planner.scene.builtin import SCENE_NAMES, default_launch_points

        if scene.source is not None or scene.name not in SCENE_NAMES:
            raise SceneError(f"scene {scene.name!r} has no default launch points: give "
                             f"{n_uavs} launch points in the config (fleet vehicles' launch_enu_m)")
        pts = default_launch_points(scene.name, n_uavs)
    if pts.shape != (n_uavs, 3) or not np.all(np.isfinite(pts)):
        raise SceneError(f"launch points: expected ({n_uavs}, 3) finite values, got {pts.shape}")
    return pts


__all__ = ["launch_points"]
