"""Loading user meshes: every broken-file case gives a clear MeshError naming the file; messy
meshes load with their repairs reported; writing and reading back."""

from __future__ import annotations

import logging
import os
from pathlib import Path

import numpy as np
import pytest
import trimesh
from scene_helpers import body_labels, box, check_outward, ground, write_messy

from planner.errors import MeshError
from planner.params import GeoOrigin, SceneLimits
from planner.scene import build_scene, load_scene, resolve_scene, write_scene_mesh


def expect_error(path: Path, match: str, **kw: object) -> MeshError:
    with pytest.raises(MeshError, match=match) as info:
        load_scene(path, GeoOrigin(), None, SceneLimits(), **kw)  # type: ignore[arg-type]
    err = info.value
    assert err.path == str(path)
    assert str(path) in str(err)
    return err


def write_text(path: Path, text: str) -> Path:
    path.write_text(text)
    return path


def test_missing_and_directory(tmp_path: Path) -> None:
    expect_error(tmp_path / "nope.obj", "file not found")
    expect_error(tmp_path, "is a directory")


@pytest.mark.skipif(os.geteuid() == 0, reason="root reads any file")
def test_unreadable(tmp_path: Path) -> None:
    p = write_text(tmp_path / "locked.obj", "v 0 0 0\n")
    p.chmod(0)
    expect_error(p, "cannot read")


def test_unknown_format(tmp_path: Path) -> None:
    expect_error(write_text(tmp_path / "scene.xyz", "1 2 3\n"), "unknown mesh format '.xyz'")
    expect_error(write_text(tmp_path / "scene", "1 2 3\n"), "unknown mesh format")


@pytest.mark.parametrize("ext", [".obj", ".ply", ".stl", ".off", ".glb"])
def test_garbage(tmp_path: Path, ext: str) -> None:
    rng = np.random.default_rng(3)
    p = tmp_path / f"garbage{ext}"
    p.write_bytes(rng.integers(0, 256, 3000, dtype=np.uint8).tobytes())
    expect_error(p, "cannot parse|binary or corrupt|no triangles")


def test_text_garbage_obj(tmp_path: Path) -> None:
    expect_error(write_text(tmp_path / "words.obj", "hello world\nthis is not a mesh\n"),
                 "no triangles")


def test_empty(tmp_path: Path) -> None:
    expect_error(write_text(tmp_path / "empty.obj", ""), "file is empty")
    expect_error(write_text(tmp_path / "points.obj", "v 0 0 0\nv 1 0 0\nv 0 1 0\n"),
                 "no triangles")
    expect_error(write_text(tmp_path / "degenerate.obj", "v 0 0 0\nv 1 0 0\nv 2 0 0\nf 1 2 3\n"),
                 "degenerate")


@pytest.mark.parametrize("bad", ["nan", "inf", "-inf"])
def test_non_finite(tmp_path: Path, bad: str) -> None:
    p = write_text(tmp_path / f"{bad}.obj", f"v 0 0 0\nv {bad} 0 0\nv 0 1 0\nf 1 2 3\n")
    expect_error(p, "NaN or infinite")
    ply = ("ply\nformat ascii 1.0\nelement vertex 3\nproperty float x\nproperty float y\n"
           "property float z\nelement face 1\nproperty list uchar int vertex_indices\n"
           f"end_header\n0 0 0\n0 {bad} 0\n0 1 0\n3 0 1 2\n")
    expect_error(write_text(tmp_path / f"{bad}.ply", ply), "NaN or infinite")


def test_too_large(tmp_path: Path) -> None:
    p = write_text(tmp_path / "big.obj", "v 0 0 0\nv 5000 0 0\nv 0 1 0\nf 1 2 3\n")
    expect_error(p, "larger than the limit max_extent_m")
    b = box((0, 0), (10, 10, 10))
    b.export(str(tmp_path / "box.stl"))
    with pytest.raises(MeshError, match="max_faces") as info:
        load_scene(tmp_path / "box.stl", GeoOrigin(), None, SceneLimits(max_faces=10))
    assert "box.stl" in str(info.value)


def test_messy_mesh_large_coordinates(tmp_path: Path, caplog: pytest.LogCaptureFixture) -> None:
    p = write_messy(tmp_path / "messy.obj", (5e6, 5e6, 50.0))
    with caplog.at_level(logging.WARNING, logger="planner.scene.mesh_io"):
        s = load_scene(p, GeoOrigin(), None, SceneLimits())
    text = " | ".join(s.warnings)
    for part in ("duplicate faces", "degenerate", "winding", "ground detected at z = 50.00",
                 "very large coordinates", "offset_enu_m"):
        assert part in text
    assert any("very large coordinates" in r.getMessage() for r in caplog.records)
    assert np.allclose(s.offset_enu_m, [5e6, 5e6, 0.0])
    assert s.ground_z_m == pytest.approx(50.0)
    assert np.allclose(s.bounds_m, [[-30, -30, 50], [30, 30, 70]])
    assert s.origin == GeoOrigin()
    assert len(s.mesh.faces) == 288 + 24  # duplicates and the degenerate face removed
    assert s.sha256 == __import__("hashlib").sha256(p.read_bytes()).hexdigest()


def test_messy_mesh_ground_override(tmp_path: Path) -> None:
    p = write_messy(tmp_path / "messy.ply", (100.0, -40.0, 50.0))
    s = load_scene(p, GeoOrigin(), 50.0, SceneLimits())
    assert s.ground_z_m == 0.0
    assert np.allclose(s.offset_enu_m, [0, 0, 50.0])
    assert s.bounds_m[0, 2] == pytest.approx(0.0)
    assert s.origin.alt == pytest.approx(GeoOrigin().alt + 50.0)
    assert s.origin.lat == pytest.approx(GeoOrigin().lat)
    ground_up = s.ground_faces & (s.mesh.face_normals[:, 2] > 0)
    assert ground_up.sum() == 288  # every ground-plane face faces up after the repairs
    bm = trimesh.Trimesh(s.mesh.vertices, s.mesh.faces[~s.ground_faces], process=False)
    assert len(np.unique(body_labels(bm))) == 2  # two bodies kept
    check_outward(bm)
    # the load arguments rebuild the same scene
    assert s.load_ground_z_m == 50.0 and s.load_origin == GeoOrigin()
    again = load_scene(p, s.load_origin, s.load_ground_z_m, SceneLimits())
    assert np.array_equal(again.mesh.vertices, s.mesh.vertices) and again.origin == s.origin
    # without the override: reported, mesh not moved
    s2 = load_scene(p, GeoOrigin(), None, SceneLimits())
    assert s2.ground_z_m == pytest.approx(50.0) and s2.bounds_m[0, 2] == pytest.approx(50.0)
    assert any("ground detected" in w for w in s2.warnings)


def test_non_watertight_and_two_bodies(tmp_path: Path) -> None:
    """Boxes without bottom faces, one inverted, sharing the ground's vertices."""
    g = ground(30.0)
    parts = [g]
    for c, size, inv in (((0.0, 0.0), (10.0, 10.0, 20.0), False),
                         ((20.0, 5.0), (10.0, 10.0, 10.0), True)):
        b = box(c, size)
        keep = b.face_normals[:, 2] > -0.5  # drop the bottom
        b = trimesh.Trimesh(b.vertices, b.faces[keep])
        if inv:
            b.invert()
        parts.append(b)
    m = trimesh.util.concatenate(parts)
    m.merge_vertices()
    m.export(str(tmp_path / "open.off"))
    s = load_scene(tmp_path / "open.off", GeoOrigin(), None, SceneLimits())
    bm = trimesh.Trimesh(s.mesh.vertices, s.mesh.faces[~s.ground_faces], process=False)
    check_outward(bm)


def test_glb_scene_graph(tmp_path: Path) -> None:
    """A glTF scene with two geometries and node transforms; glTF is y-up."""
    sc = trimesh.Scene()
    a = trimesh.creation.box(extents=(10, 4, 10))  # y is up in glTF: 4 m tall
    tf = np.eye(4)
    tf[:3, 3] = (30.0, 2.0, -5.0)  # east 30, up 2 (centre), south 5 ... in y-up coordinates
    sc.add_geometry(a, transform=tf)
    sc.add_geometry(trimesh.creation.box(extents=(2, 2, 2)))
    sc.export(str(tmp_path / "two.glb"))
    s = load_scene(tmp_path / "two.glb", GeoOrigin(), None, SceneLimits())
    assert len(s.mesh.faces) == 24
    b = s.bounds_m
    assert b[1, 0] == pytest.approx(35.0) and b[1, 2] == pytest.approx(4.0)
    assert b[1, 1] == pytest.approx(10.0)  # glTF z = -5 +- 5 -> north = 5 +- 5
    assert any("concatenated 2" in w for w in s.warnings)


@pytest.mark.parametrize("ext", [".ply", ".obj", ".stl", ".off", ".glb"])
def test_write_and_read_back(tmp_path: Path, ext: str) -> None:
    demo = build_scene("demo")
    p = write_scene_mesh(demo, tmp_path / f"demo{ext}")
    s = load_scene(p, GeoOrigin(), None, SceneLimits())
    assert np.allclose(s.bounds_m, demo.bounds_m, atol=1e-4)
    assert s.mesh.area == pytest.approx(demo.mesh.area, rel=1e-6)
    assert s.ground_z_m == pytest.approx(0.0)
    if ext == ".ply":
        assert s.sha256 == demo.sha256  # the built-in sha is that of its PLY export


def test_write_errors(tmp_path: Path) -> None:
    demo = build_scene("demo")
    with pytest.raises(MeshError, match=r"cannot write format '\.xyz'"):
        write_scene_mesh(demo, tmp_path / "demo.xyz")
    with pytest.raises(MeshError, match="does not exist"):
        write_scene_mesh(demo, tmp_path / "nodir" / "demo.ply")
    p = write_scene_mesh(demo, tmp_path / "noext")
    assert p.read_bytes().startswith(b"ply")


def test_resolve_scene(tmp_path: Path) -> None:
    assert resolve_scene("demo").name == "demo"
    p = write_scene_mesh(build_scene("demo"), tmp_path / "d.obj")
    assert resolve_scene(str(p)).source == str(p)
    from planner.errors import SceneError

    with pytest.raises(SceneError, match="built-in scenes: demo"):
        resolve_scene("nosuch")
    with pytest.raises(MeshError, match="file not found"):
        resolve_scene(str(tmp_path / "nosuch.obj"))
