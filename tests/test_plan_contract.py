"""The plan file as a contract for outside tools (issue 13 part 4): the recorded transform from
the mesh file's coordinates to the plan's ENU frame, the mesh path relative to the plan file
(moved plans, copied plans, older files, a missing mesh), and the axis limits of ``show``."""

from __future__ import annotations

import json
import os
import shutil
from pathlib import Path

import numpy as np
import pytest
import trimesh
from mpl_toolkits.mplot3d import proj3d
from scipy.spatial import cKDTree

from daemon.cli import main
from daemon.reports import plan_figure
from planner.errors import MeshError, PlanFileError
from planner.io import Plan, VehiclePlan, plan_params_dict, read_plan, write_plan
from planner.params import GeoOrigin, PlannerParams, SceneLimits
from planner.scene import Scene, load_scene
from planner.traj import PiecewiseQuintic, hold
from planner.yardstick import scene_of_plan, scene_reload_args


def _raw_mesh(e0: float, n0: float, ground: float, y_up: bool = False, side_m: float = 60.0,
              height_m: float = 8.0) -> trimesh.Trimesh:
    """A side x side m ground sheet with a 10 x 10 x height m block in its middle, corner
    (e0, n0), ground at z."""
    s = side_m
    sheet = trimesh.Trimesh([[0, 0, 0], [s, 0, 0], [s, s, 0], [0, s, 0]],
                            [[0, 1, 2], [0, 2, 3]], process=False)
    block = trimesh.creation.box((10, 10, height_m))
    block.apply_translation([s / 2, s / 2, height_m / 2])
    m = trimesh.util.concatenate([sheet, block])
    m.apply_translation([e0, n0, ground])
    if y_up:  # glTF stores (x, z, -y) for an ENU point (x, y, z)
        v = np.asarray(m.vertices)
        m = trimesh.Trimesh(np.column_stack([v[:, 0], v[:, 2], -v[:, 1]]), m.faces,
                            process=False)
    return m


def _raw_vertices(path: Path) -> np.ndarray:
    """The vertices as stored in the file (glTF: world coordinates), read without repairs."""
    loaded = trimesh.load(str(path), process=False)
    if isinstance(loaded, trimesh.Scene):
        loaded = trimesh.util.concatenate(loaded.dump())
    return np.asarray(loaded.vertices, dtype=np.float64)


def _hover_plan(scene: Scene, params: PlannerParams | None = None) -> Plan:
    """A valid one-vehicle plan: 10 s at rest 6 m above a launch point on open ground."""
    p = params or PlannerParams()
    launch = np.array([-20.0, -20.0, scene.ground_z_m])
    tr = hold(launch + np.array([0.0, 0.0, 6.0]), 0.0, 10.0)
    return Plan(origin=scene.origin, scene_path=scene.source, scene_sha256=scene.sha256,
                params=plan_params_dict(p, n_uavs=1, **scene_reload_args(scene)),
                vehicles=[VehiclePlan("uav1", launch, tr, [])], scene_name=scene.name)


def _same_points(a: np.ndarray, b: np.ndarray, tol: float) -> None:
    assert float(cKDTree(b).query(a)[0].max()) < tol
    assert float(cKDTree(a).query(b)[0].max()) < tol


@pytest.mark.parametrize(("fmt", "ground_given"), [("ply", True), ("obj", False),
                                                    ("glb", True)])
def test_recorded_transform_maps_file_vertices_to_plan_enu(tmp_path: Path, fmt: str,
                                                           ground_given: bool) -> None:
    e0, n0, g = 512_345.0, 5_403_210.0, 312.5  # UTM-like coordinates, ground far above 0
    src = tmp_path / f"city.{fmt}"
    _raw_mesh(e0, n0, g, y_up=fmt == "glb").export(str(src))
    scene = load_scene(src, GeoOrigin(), g if ground_given else None, SceneLimits())
    assert np.abs(scene.bounds_m[:, :2]).max() < 100  # recentred
    (tmp_path / "plans").mkdir()
    out = write_plan(_hover_plan(scene), tmp_path / "plans" / "plan.json")
    plan = read_plan(out)
    m = plan.scene_file_to_enu()
    assert m is not None and m.shape == (4, 4)
    raw = _raw_vertices(src)
    enu = (np.column_stack([raw, np.ones(len(raw))]) @ m.T)[:, :3]
    tol = 1e-2 if fmt == "glb" else 1e-6  # glTF stores float32 (about 1 mm at 5e6 m)
    _same_points(enu, np.asarray(scene.mesh.vertices), tol)
    derived = plan.params["derived"]
    ground_enu = float(enu[:, 2].min())
    assert derived["scene_ground_z_m"] == pytest.approx(ground_enu, abs=tol)
    assert ground_enu == pytest.approx(0.0 if ground_given else g, abs=tol)
    assert np.allclose(m[:3, 3], -np.asarray(derived["scene_offset_enu_m"]))
    bad = read_plan(out)
    bad.params["derived"]["scene_file_to_enu"] = m[:3].tolist()
    with pytest.raises(PlanFileError, match="scene_file_to_enu"):
        bad.scene_file_to_enu()
    # the plan reloads the same scene from the file alone
    again = scene_of_plan(plan, plan.planner_params())
    assert np.array_equal(again.mesh.vertices, scene.mesh.vertices)


def _plan_dir_with_mesh(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> Path:
    """tmp/A/plan.json and tmp/A/meshes/site.ply, the mesh given relative to the cwd."""
    (tmp_path / "A" / "meshes").mkdir(parents=True)
    _raw_mesh(-30.0, -30.0, 0.0).export(str(tmp_path / "A" / "meshes" / "site.ply"))
    monkeypatch.chdir(tmp_path)
    scene = load_scene("A/meshes/site.ply", GeoOrigin(), None, SceneLimits())
    return write_plan(_hover_plan(scene), "A/plan.json")


def test_moved_plan_evaluates_from_another_directory(tmp_path: Path,
                                                     monkeypatch: pytest.MonkeyPatch,
                                                     capsys: pytest.CaptureFixture[str]) -> None:
    plan_file = _plan_dir_with_mesh(tmp_path, monkeypatch)
    sc = json.loads(plan_file.read_text())["scene"]
    assert sc["path"] == "meshes/site.ply" and sc["path_base"] == "plan_file"
    # copied alone (as into a mission directory): found where it was when written
    (tmp_path / "alone").mkdir()
    shutil.copyfile(plan_file, tmp_path / "alone" / "plan.json")
    alone = read_plan(tmp_path / "alone" / "plan.json")
    assert alone.scene_path == str(tmp_path / "A" / "meshes" / "site.ply")
    scene_of_plan(alone, alone.planner_params())
    # moved with its mesh: found next to it, from another directory
    os.rename(tmp_path / "A", tmp_path / "B")
    (tmp_path / "elsewhere").mkdir()
    monkeypatch.chdir(tmp_path / "elsewhere")
    moved = tmp_path / "B" / "plan.json"
    assert read_plan(moved).scene_path == str(tmp_path / "B" / "meshes" / "site.ply")
    assert main(["evaluate", str(moved)]) == 0
    assert "valid" in capsys.readouterr().out
    # the copy's mesh gone: the error names every place tried
    lost = read_plan(tmp_path / "alone" / "plan.json")
    with pytest.raises(MeshError) as info:
        scene_of_plan(lost, lost.planner_params())
    msg = str(info.value)
    assert str(tmp_path / "alone" / "meshes" / "site.ply") in msg
    assert str(tmp_path / "A" / "meshes" / "site.ply") in msg
    assert main(["evaluate", str(tmp_path / "alone" / "plan.json")]) == 2
    assert "looked at" in capsys.readouterr().err


def test_older_plan_files_with_as_given_paths_still_read(tmp_path: Path,
                                                         monkeypatch: pytest.MonkeyPatch) -> None:
    plan_file = _plan_dir_with_mesh(tmp_path, monkeypatch)
    d = json.loads(plan_file.read_text())
    mesh = tmp_path / "A" / "meshes" / "site.ply"
    for path in (str(mesh), "A/meshes/site.ply"):  # absolute; relative to the planning cwd
        old = {**d, "scene": {"path": path, "sha256": d["scene"]["sha256"],
                              "name": d["scene"]["name"]}}
        (tmp_path / "old.json").write_text(json.dumps(old))
        plan = read_plan(tmp_path / "old.json")
        assert Path(plan.scene_path).resolve() == mesh.resolve()
        scene_of_plan(plan, plan.planner_params())
    # rewritten, it gets the relative form
    out = write_plan(plan, tmp_path / "A" / "new.json")
    assert json.loads(out.read_text())["scene"]["path"] == "meshes/site.ply"


def _swinging_plan(scene: Scene) -> Plan:
    """One segment whose x, y and z swing well outside the scene between 2 s samples."""
    a = 10.0  # s(t) = a t (t - 2)(t - 4): zero at t = 0, 2, 4, extremes +-3.08 a
    swing = [0.0, 8 * a, -6 * a, a, 0.0, 0.0]
    c = np.zeros((1, 4, 6))
    c[0, 0] = swing
    c[0, 1] = swing
    c[0, 2] = [x * 0.5 for x in swing]
    c[0, :3, 0] += [25.0, 25.0, 12.0]
    tr = PiecewiseQuintic([0.0], [4.0], c)
    return Plan(origin=scene.origin, scene_path=None, scene_sha256="", params={},
                vehicles=[VehiclePlan("uav1", np.array([25.0, 25.0, 0.0]), tr, [])],
                scene_name="swing")


def test_show_limits_hold_every_sampled_point_and_flat_scene_labels(tmp_path: Path) -> None:
    import matplotlib.pyplot as plt

    src = tmp_path / "flat.ply"
    _raw_mesh(-30.0, -30.0, 0.0).export(str(src))
    scene = load_scene(src, GeoOrigin(), None, SceneLimits())
    plan = _swinging_plan(scene)
    fig = plan_figure(plan, scene)
    try:
        top, ax3 = fig.axes[0], fig.axes[1]
        _, pos = plan.vehicles[0].trajectory.sample(0.001)
        assert pos[:, 0].max() > scene.bounds_m[1, 0] + 20  # the swing leaves the scene
        for ax, axes in ((top, "xy"), (ax3, "xyz")):
            for k, name in enumerate(axes):
                lo, hi = getattr(ax, f"get_{name}lim")()
                assert lo <= pos[:, k].min() and pos[:, k].max() <= hi, (name, lo, hi)
                assert lo <= scene.bounds_m[0, k] and scene.bounds_m[1, k] <= hi
        # a flat scene (400 m square, 3 m high) with a hover: the 3D z ticks do not overlap
        _raw_mesh(-200.0, -200.0, 0.0, side_m=400.0, height_m=3.0).export(str(src))
        wide = load_scene(src, GeoOrigin(), None, SceneLimits())
        plt.close(fig)
        fig = plan_figure(_hover_plan(wide), wide)
        fig.tight_layout()
        fig.canvas.draw()
        ax3 = fig.axes[1]
        lo, hi = ax3.get_zlim()
        zt = [z for z in ax3.get_zticks() if lo <= z <= hi]
        assert len(zt) >= 2
        x0, y0 = ax3.get_xlim()[0], ax3.get_ylim()[0]
        u, v, _ = proj3d.proj_transform(np.full(len(zt), x0), np.full(len(zt), y0),
                                        np.array(zt), ax3.get_proj())
        px = ax3.transData.transform(np.column_stack([u, v]))
        gap_px = float(np.min(np.linalg.norm(np.diff(px, axis=0), axis=1)))
        label_px = ax3.zaxis.get_ticklabels()[0].get_fontsize() * fig.dpi / 72.0
        assert gap_px > 1.5 * label_px, f"z ticks {gap_px:.1f} px apart, labels {label_px:.1f} px"
        for axis in (ax3.xaxis, ax3.yaxis, ax3.zaxis):  # axis titles inside the picture
            box = axis.label.get_window_extent()
            assert fig.bbox.x0 <= box.x0 and box.x1 <= fig.bbox.x1, axis.label.get_text()
    finally:
        plt.close(fig)
