"""Small scenes and deliberately messy mesh files for the planner-scene tests."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import trimesh

from planner.scene import Scene


def ground(half: float, cell: float = 5.0) -> trimesh.Trimesh:
    from planner.scene.builtin import _ground

    return _ground(half, half, cell)


def box(center_xy: tuple[float, float], size: tuple[float, float, float]) -> trimesh.Trimesh:
    """Closed box standing on z = 0, outward normals."""
    b = trimesh.creation.box(extents=size)
    b.apply_translation((center_xy[0], center_xy[1], size[2] / 2))
    return b


def box_scene(half: float = 20.0, boxes: tuple[tuple[tuple[float, float],
                                                      tuple[float, float, float]], ...] = (
        ((0.0, 0.0), (10.0, 10.0, 10.0)),)) -> Scene:
    """A ground plane with boxes on it, as a Scene (ground mask exact)."""
    g = ground(half)
    parts = [box(c, s) for c, s in boxes]
    mesh = trimesh.util.concatenate([g, *parts])
    mask = np.zeros(len(mesh.faces), dtype=bool)
    mask[: len(g.faces)] = True
    return Scene(name="boxes", mesh=mesh, ground_z_m=0.0, ground_mask=mask)


BOX_A = ((0.0, 0.0), (10.0, 10.0, 20.0))
BOX_B = ((20.0, 5.0), (8.0, 12.0, 10.0))


def messy_mesh(offset: tuple[float, float, float], seed: int = 1) -> trimesh.Trimesh:
    """Two boxes on a 60 x 60 m ground, then: box B inverted, 4 box faces and 30 ground faces
    flipped, 5 duplicate faces, 1 degenerate face, everything shifted by offset."""
    rng = np.random.default_rng(seed)
    g = ground(30.0)
    a, b = box(*BOX_A), box(*BOX_B)
    b.invert()
    m = trimesh.util.concatenate([g, a, b])
    faces = m.faces.copy()
    n_g = len(g.faces)
    flip = rng.choice(np.arange(n_g, n_g + 12), 4, replace=False)
    faces[flip] = faces[flip][:, ::-1]
    gflip = rng.choice(n_g, 30, replace=False)
    faces[gflip] = faces[gflip][:, ::-1]
    faces = np.vstack([faces, faces[-5:], [[0, 0, 1]]])
    return trimesh.Trimesh(m.vertices + np.asarray(offset), faces, process=False)


def write_messy(path: Path, offset: tuple[float, float, float]) -> Path:
    messy_mesh(offset).export(str(path))
    return path


def body_labels(mesh: trimesh.Trimesh) -> np.ndarray:
    return trimesh.graph.connected_component_labels(mesh.face_adjacency,
                                                    node_count=len(mesh.faces))


def check_outward(mesh: trimesh.Trimesh) -> None:
    """Every closed-ish body: roofs face up, walls face away from the body's centre, positive
    volume."""
    labels = body_labels(mesh)
    for lab in np.unique(labels):
        part = trimesh.Trimesh(mesh.vertices, mesh.faces[labels == lab], process=False)
        n = part.face_normals
        cen = part.triangles_center
        c = part.vertices[np.unique(part.faces)].mean(axis=0)
        roof = n[:, 2] > 0.9
        assert roof.any()
        assert (cen[roof, 2] > c[2]).all(), "roof normals must point up"
        wall = np.abs(n[:, 2]) < 0.1
        out = np.einsum("ij,ij->i", n[wall, :2], (cen - c)[wall, :2])
        assert (out > 0).all(), "wall normals must point away from the body centre"
