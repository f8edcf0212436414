"""The built-in procedural scenes: seeded, deterministic, metres, z up, local ENU, ground at z=0.

- ``demo``   100 x 80 m, 4 buildings 8 to 25 m (an L block, a tower, a gabled house, a block);
- ``school`` 300 x 250 m, 12 modern buildings 8 to 40 m: L and U shapes, a 40 m tower, a long low
  hall, a round library, a T block, a courtyard ring, a rotated slab, ...;
- ``town``   160 x 160 m, 30 gabled houses (ridges 6 to 20 m) in a 6 x 5 grid of lots with
  6 to 10 m wide streets;
- ``school4`` 600 x 500 m: ``school`` tiled 2 x 2 (48 buildings; the planner's cost-growth
  bench: a scene 4 times larger);
- ``castle`` 200 x 200 m, mostly open: a 35 m keep with a flag pole, a curtain wall with round
  corner towers (conical roofs), wall towers and a gatehouse, a cluster of thin poles (the
  paper's "bamboo structure") and a thin garden wall;
- ``tower``  120 x 120 m open ground, an 18 x 18 x 96 m clock tower with a roof spire;
- ``statue`` 100 x 60 m open ground, a slender 8 x 5 x 20 m figure on a plinth
  (both in planner.scene.builtin_tall).

Each building is a closed extruded prism (shapely polygon, ``trimesh.creation.extrude_polygon``);
pitched roofs are part of the house prism (a pentagonal profile extruded along the ridge), tower
roofs are cones embedded 0.2 m into the tower top (no coplanar internal faces). Buildings stand on
a ground grid of 5 m cells at z = 0. The south strip of every scene is kept free: the default
launch points lie there, ``launch spacing`` apart, ordered centre, +1, -1, +2, ... so that the
points for n vehicles are the first n of the nine.
"""

from __future__ import annotations

import math
import os
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
import trimesh
from shapely.geometry import Polygon

from planner.arrays import FloatArray
from planner.errors import SceneError
from planner.params import GeoOrigin, SceneLimits
from planner.scene import builtin_tall as scenes_tall
from planner.scene.mesh_io import load_scene
from planner.scene.parts import ROOF_EMBED_M
from planner.scene.parts import oriented as _oriented
from planner.scene.parts import prism as _prism
from planner.scene.parts import rect as _rect
from planner.scene.scene import Scene

SCENE_NAMES = ("demo", "school", "town", "castle", "tower", "statue", "school4")
MAX_LAUNCH_POINTS = 9

GROUND_CELL_M = 5.0  # ground grid cell: fine enough for sampling and for the ground-margin rule


@dataclass(frozen=True)
class _Layout:
    half_x_m: float  # ground plane is [-half_x, half_x] x [-half_y, half_y]
    half_y_m: float
    launch_y_m: float  # launch line (south strip, free of buildings)
    launch_x0_m: float  # centre of the launch line
    launch_spacing_m: float
    seed: int


_LAYOUTS: dict[str, _Layout] = {
    "demo": _Layout(50.0, 40.0, -34.0, 0.0, 12.0, 11),
    "school": _Layout(150.0, 125.0, -117.0, 0.0, 15.0, 22),
    "town": _Layout(80.0, 80.0, -73.0, 0.0, 15.0, 33),
    "castle": _Layout(100.0, 100.0, -92.0, 0.0, 15.0, 44),
    "tower": _Layout(60.0, 60.0, -52.0, 0.0, 15.0, 55),
    "statue": _Layout(50.0, 30.0, -24.0, 0.0, 12.0, 66),
    # school tiled 2 x 2 (the cost-growth bench, issue 13): the school layout's seed, so every
    # tile is the school; launch strip 8 m inside the south edge, as school's
    "school4": _Layout(300.0, 250.0, -242.0, 0.0, 15.0, 22),
}


# ----------------------------------------------------------------------------- primitives


def _l_shape(x0: float, y0: float, w: float, d: float, arm: float) -> Polygon:
    """L with its corner at (x0, y0): a w-long arm along x and a d-long arm along y."""
    return Polygon([(x0, y0), (x0 + w, y0), (x0 + w, y0 + arm), (x0 + arm, y0 + arm),
                    (x0 + arm, y0 + d), (x0, y0 + d)])


def _u_shape(x0: float, y0: float, w: float, d: float, arm: float) -> Polygon:
    """U open to the south: base along the north side."""
    return Polygon([(x0, y0), (x0 + arm, y0), (x0 + arm, y0 + d - arm),
                    (x0 + w - arm, y0 + d - arm), (x0 + w - arm, y0), (x0 + w, y0),
                    (x0 + w, y0 + d), (x0, y0 + d)])


def _t_shape(cx: float, cy: float, w: float, d: float, stem: float) -> Polygon:
    """T: a bar of width ``stem`` along the north side, a stem of the same width going south."""
    x0, y0 = cx - w / 2, cy - d / 2
    s2 = stem / 2
    return Polygon([(cx - s2, y0), (cx + s2, y0), (cx + s2, y0 + d - stem), (x0 + w, y0 + d - stem),
                    (x0 + w, y0 + d), (x0, y0 + d), (x0, y0 + d - stem), (cx - s2, y0 + d - stem)])


def _ring(cx: float, cy: float, outer: float, inner: float) -> Polygon:
    i = inner / 2
    return Polygon(_rect(cx, cy, outer, outer).exterior.coords,
                   [[(cx - i, cy - i), (cx - i, cy + i), (cx + i, cy + i), (cx + i, cy - i)]])


def _circle(cx: float, cy: float, r: float, sections: int = 24) -> Polygon:
    a = np.linspace(0.0, 2 * math.pi, sections, endpoint=False)
    return Polygon(np.column_stack([cx + r * np.cos(a), cy + r * np.sin(a)]))


def _house(cx: float, cy: float, w: float, d: float, angle_deg: float,
           eave_m: float, ridge_m: float) -> trimesh.Trimesh:
    """Gabled house: w across the ridge, d along it, ridge direction = y rotated by angle."""
    profile = Polygon([(-w / 2, 0.0), (w / 2, 0.0), (w / 2, eave_m), (0.0, ridge_m),
                       (-w / 2, eave_m)])
    mesh = trimesh.creation.extrude_polygon(profile, d)  # vertices (u, z, e), e in [0, d]
    a = math.radians(angle_deg)
    across = np.array([math.cos(a), math.sin(a)])
    along = np.array([-math.sin(a), math.cos(a)])
    m = np.eye(4)
    m[:2, 0] = across
    m[:2, 1] = 0.0
    m[2, 0], m[2, 1], m[2, 2] = 0.0, 1.0, 0.0
    m[:2, 2] = along
    m[:2, 3] = np.array([cx, cy]) - along * d / 2
    mesh.apply_transform(m)
    return _oriented(mesh)


def _tower(cx: float, cy: float, r: float, top_m: float, roof_rise_m: float | None,
           sections: int = 24) -> list[trimesh.Trimesh]:
    parts = [_prism(_circle(cx, cy, r, sections), 0.0, top_m)]
    if roof_rise_m:
        cone = trimesh.creation.cone(radius=r + 0.6, height=roof_rise_m + ROOF_EMBED_M,
                                     sections=sections)
        cone.apply_translation((cx, cy, top_m - ROOF_EMBED_M))
        parts.append(_oriented(cone))
    return parts


def _ground(half_x: float, half_y: float, cell: float = GROUND_CELL_M) -> trimesh.Trimesh:
    nx = max(1, round(2 * half_x / cell))
    ny = max(1, round(2 * half_y / cell))
    xs = np.linspace(-half_x, half_x, nx + 1)
    ys = np.linspace(-half_y, half_y, ny + 1)
    gx, gy = np.meshgrid(xs, ys, indexing="ij")
    verts = np.column_stack([gx.ravel(), gy.ravel(), np.zeros(gx.size)])
    idx = np.arange(gx.size).reshape(nx + 1, ny + 1)
    a, b = idx[:-1, :-1].ravel(), idx[1:, :-1].ravel()
    c, d = idx[1:, 1:].ravel(), idx[:-1, 1:].ravel()
    faces = np.vstack([np.column_stack([a, b, c]), np.column_stack([a, c, d])])
    return trimesh.Trimesh(verts, faces, process=False)  # counter-clockwise from above: up


# ----------------------------------------------------------------------------- scenes


def _jit(rng: np.random.Generator, lo: float, hi: float) -> float:
    return float(rng.uniform(lo, hi))


def _demo(rng: np.random.Generator) -> list[trimesh.Trimesh]:
    parts = [
        _prism(_l_shape(-40.0, -8.0, 28.0, 24.0, 10.0), 0.0, _jit(rng, 11.0, 13.0)),
        _prism(_rect(4.0, 18.0, 10.0, 10.0), 0.0, _jit(rng, 23.0, 25.0)),
        _house(30.0, -2.0, 12.0, 18.0, _jit(rng, -5.0, 5.0), 8.0, _jit(rng, 11.0, 12.0)),
        _prism(_rect(4.0, -10.0, 18.0, 12.0), 0.0, _jit(rng, 14.0, 16.0)),
    ]
    return parts


def _school(rng: np.random.Generator) -> list[trimesh.Trimesh]:
    h = _jit
    polys_heights = [
        (_l_shape(-130.0, 50.0, 60.0, 50.0, 16.0), h(rng, 17.0, 19.0)),  # main building (L)
        (_u_shape(-48.0, 60.0, 56.0, 40.0, 14.0), h(rng, 13.0, 15.0)),  # classrooms (U)
        (_rect(55.0, 85.0, 18.0, 18.0), 40.0),  # tower
        (_rect(110.0, 80.0, 36.0, 24.0), h(rng, 21.0, 23.0)),
        (_rect(-110.0, 10.0, 40.0, 16.0, 25.0), h(rng, 15.0, 17.0)),  # rotated slab
        (_circle(-45.0, 10.0, 14.0), h(rng, 11.0, 13.0)),  # round library
        (_t_shape(25.0, 15.0, 50.0, 40.0, 16.0), h(rng, 19.0, 21.0)),
        (_ring(100.0, 15.0, 44.0, 20.0), h(rng, 14.0, 16.0)),  # courtyard block
        (_rect(-75.0, -60.0, 100.0, 26.0), h(rng, 8.5, 9.5)),  # long low hall
        (_rect(20.0, -55.0, 30.0, 30.0), h(rng, 29.0, 31.0)),
        (_rect(75.0, -65.0, 20.0, 14.0), 8.0),  # pavilion
        (_rect(120.0, -45.0, 22.0, 40.0), h(rng, 25.0, 27.0)),
    ]
    return [_prism(p, 0.0, z) for p, z in polys_heights]


def _town(rng: np.random.Generator) -> list[trimesh.Trimesh]:
    x_lo, x_hi, y_lo, y_hi = -76.0, 76.0, -58.0, 76.0
    ncol, nrow, street = 6, 5, 6.0
    px, py = (x_hi - x_lo) / ncol, (y_hi - y_lo) / nrow
    parts = []
    for i in range(ncol):
        for j in range(nrow):
            ridge_along_y = bool(rng.integers(0, 2))
            lot_w, lot_d = px - street, py - street  # extents of the lot in x and y
            ex = _jit(rng, 0.7, 1.0) * lot_w  # building extents in x, y
            ey = _jit(rng, 0.7, 1.0) * lot_d
            cx = x_lo + (i + 0.5) * px + _jit(rng, -0.5, 0.5) * (lot_w - ex)
            cy = y_lo + (j + 0.5) * py + _jit(rng, -0.5, 0.5) * (lot_d - ey)
            ridge = _jit(rng, 6.0, 20.0)
            rise = min(_jit(rng, 2.0, 5.0), ridge - 3.5)
            w, d, ang = (ex, ey, 0.0) if ridge_along_y else (ey, ex, 90.0)
            parts.append(_house(cx, cy, w, d, ang, ridge - rise, ridge))
    return parts


def _castle(rng: np.random.Generator) -> list[trimesh.Trimesh]:
    half, thick, wall_h, gate = 50.0, 2.5, 12.0, 5.0
    parts: list[trimesh.Trimesh] = []
    # curtain walls (south wall split by the gate)
    parts.append(_prism(_rect(0.0, half, 2 * half, thick), 0.0, wall_h))
    parts.append(_prism(_rect(-half, 0.0, thick, 2 * half), 0.0, wall_h))
    parts.append(_prism(_rect(half, 0.0, thick, 2 * half), 0.0, wall_h))
    seg = half - gate
    parts.append(_prism(_rect(-(gate + seg / 2), -half, seg, thick), 0.0, wall_h))
    parts.append(_prism(_rect(gate + seg / 2, -half, seg, thick), 0.0, wall_h))
    # corner towers with conical roofs, towers on the east, west and north walls
    for sx in (-1, 1):
        for sy in (-1, 1):
            parts += _tower(sx * half, sy * half, 5.5, _jit(rng, 17.0, 19.0), 7.0)
    for cx, cy in ((-half, 0.0), (half, 0.0), (0.0, half)):
        parts += _tower(cx, cy, 4.5, _jit(rng, 15.0, 16.5), 5.0)
    # gatehouse: two square towers flanking the gate
    for sx in (-1, 1):
        parts.append(_prism(_rect(sx * (gate + 4.0), -half, 8.0, 8.0), 0.0, 17.0))
    # the keep and a thin flag pole on it
    parts.append(_prism(_rect(0.0, 8.0, 22.0, 22.0), 0.0, 35.0))
    parts.append(_prism(_rect(6.0, 14.0, 0.3, 0.3), 35.0 - ROOF_EMBED_M, 42.0))
    # a "bamboo structure": a cluster of thin poles, and a thin garden wall
    for k in range(9):
        a = 2 * math.pi * k / 9
        r = 3.0 + 2.0 * (k % 2)
        parts.append(_prism(_rect(72.0 + r * math.cos(a), -20.0 + r * math.sin(a), 0.4, 0.4),
                            0.0, _jit(rng, 8.0, 14.0)))
    parts.append(_prism(_rect(-75.0, 10.0, 0.5, 40.0), 0.0, 3.0))
    return parts


def _tall(name: str) -> Callable[[np.random.Generator], list[trimesh.Trimesh]]:
    def build(rng: np.random.Generator) -> list[trimesh.Trimesh]:
        parts: list[trimesh.Trimesh] = getattr(scenes_tall, name)(rng)
        return parts

    return build


def _school4(rng: np.random.Generator) -> list[trimesh.Trimesh]:
    """``school`` tiled 2 x 2: four identical copies centred at (+-150, +-125)."""
    lay = _LAYOUTS["school"]
    tile = _school(rng)
    parts = []
    for sx in (-1, 1):
        for sy in (-1, 1):
            shift = np.array([sx * lay.half_x_m, sy * lay.half_y_m, 0.0])
            for m in tile:
                c = m.copy()
                c.apply_translation(shift)
                parts.append(c)
    return parts


_BUILDERS: dict[str, Callable[[np.random.Generator], list[trimesh.Trimesh]]] = {
    "demo": _demo, "school": _school, "town": _town, "castle": _castle,
    "tower": _tall("tower"), "statue": _tall("statue"), "school4": _school4,
}


def _check_name(name: str) -> _Layout:
    if name not in _LAYOUTS:
        raise SceneError(f"unknown scene {name!r}; built-in scenes: {', '.join(SCENE_NAMES)}")
    return _LAYOUTS[name]


def default_launch_points(name: str, n: int) -> FloatArray:
    """(n, 3) metres ENU on the ground (z = 0) in the scene's free south strip, for n = 1..9.

    Ordered centre, +s, -s, +2s, ... along x (s = launch spacing, 12 m for ``demo`` and
    ``statue``, 15 m for the others), so the points for n vehicles are the first n of the nine.
    """
    lay = _check_name(name)
    if not 1 <= n <= MAX_LAUNCH_POINTS:
        raise SceneError(f"launch points: n must be 1 to {MAX_LAUNCH_POINTS}, got {n}")
    steps = [0] + [s * k for k in range(1, 5) for s in (1, -1)]
    xs = lay.launch_x0_m + lay.launch_spacing_m * np.asarray(steps[:n], dtype=np.float64)
    return np.column_stack([xs, np.full(n, lay.launch_y_m), np.zeros(n)])


def build_scene(name: str, origin: GeoOrigin | None = None, seed: int = 0) -> Scene:
    """The built-in scene ``name`` (one of ``SCENE_NAMES``). Deterministic for a given seed.

    ``default_launch_enu_m`` holds all nine launch points (take the first n).
    """
    lay = _check_name(name)
    rng = np.random.default_rng([lay.seed, seed])
    ground = _ground(lay.half_x_m, lay.half_y_m)
    parts = _BUILDERS[name](rng)
    mesh = trimesh.util.concatenate([ground, *parts])
    assert isinstance(mesh, trimesh.Trimesh)
    mask = np.zeros(len(mesh.faces), dtype=np.bool_)
    mask[: len(ground.faces)] = True
    return Scene(
        name=name,
        mesh=mesh,
        ground_z_m=0.0,
        origin=origin or GeoOrigin(),
        offset_enu_m=np.zeros(3),
        source=None,
        default_launch_enu_m=default_launch_points(name, MAX_LAUNCH_POINTS),
        ground_mask=mask,
    )


def resolve_scene(spec: str, origin: GeoOrigin | None = None,
                  ground_z_m: float | None = None, limits: SceneLimits | None = None) -> Scene:
    """A built-in scene by name, otherwise a mesh file loaded by
    ``planner.scene.mesh_io.load_scene``.

    A spec that is neither a built-in name nor an existing path, and has no file extension, is
    reported as an unknown scene name (listing the built-in names).
    """
    if spec in _LAYOUTS:
        return build_scene(spec, origin)
    if not os.path.exists(spec) and not os.path.splitext(spec)[1]:
        _check_name(spec)
    return load_scene(spec, origin or GeoOrigin(), ground_z_m, limits or SceneLimits())
