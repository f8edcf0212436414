"""Loading a user's proxy mesh robustly, and writing scene meshes.

Formats (by extension, through trimesh): .obj .ply .stl .off .glb .gltf. glTF is y-up by its
specification; .glb/.gltf are rotated to z-up on load ((x, y, z) -> (x, -z, y)) and back on write.

What loading does, in order (every repair or adjustment is logged as a WARNING and listed in
``Scene.warnings``):

1. checks: missing, unreadable or empty file, unknown extension, more faces than
   ``SceneLimits.max_faces`` stated in the header (binary STL, PLY, OFF: planner.scene.mesh_header,
   before the file is read whole), unparsable content, no triangles, NaN or infinite vertices,
   more faces than the limit after loading, a side longer than ``SceneLimits.max_extent_m``:
   each a ``MeshError(path, reason)``;
2. several bodies or a glTF/OBJ scene graph: all triangle geometry is concatenated with its
   transforms applied (points, lines and other non-mesh geometry are dropped, with a warning);
3. repairs: merge duplicate vertices, remove degenerate faces (zero area) and duplicate faces
   (same three vertices in any order), make winding consistent inside each connected body
   (``trimesh.repair.fix_winding``), then orient each body outward: its signed volume measured
   from a point on the ground below it must be positive (exact for closed bodies, and still exact
   for the common proxy whose buildings have no bottom faces, since those would lie in the
   reference plane); a body whose volume is ~0 (an open sheet: a ground plane, a lone wall) is
   turned to face up when it is mostly horizontal, left as it is otherwise;
4. ground: without ``ground_z_m`` the ground height is detected as the lowest vertex z and a
   warning is logged when it is farther than ``SceneLimits.ground_report_m`` from 0 (the mesh is
   not moved; ``Scene.ground_z_m`` holds it and the planner measures heights from it). With
   ``ground_z_m`` (file coordinates) the mesh is shifted down by it, so the ground is at z = 0;
   since ``origin`` is the geodetic position of the file's (0, 0, 0), the scene's origin moves up
   by the same amount;
5. very large coordinates (any |x| or |y| above ``SceneLimits.recentre_threshold_m``): the mesh is
   recentred on its horizontal bounding-box centre (and on its ground, when |z| is that large
   too), the subtracted offset goes to ``Scene.offset_enu_m`` and a warning is logged. A file
   whose (0, 0, 0) is that far away is in a projected coordinate system, so the configured origin
   is then taken as the geodetic position of the recentred (0, 0, 0) (the centre of the scene).

``file_to_enu(scene)`` is the whole placement as one 4 x 4 matrix (the glTF rotation, then minus
``offset_enu_m``); plan files record it for outside tools (planner.io.planfile).
"""

from __future__ import annotations

import hashlib
import logging
import math
import os
from pathlib import Path

import numpy as np
import trimesh
from pydantic import ValidationError
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import breadth_first_order

from planner import atomic
from planner.arrays import BoolArray, FloatArray, IntArray
from planner.errors import MeshError
from planner.frames import enu_to_geodetic
from planner.params import GeoOrigin, SceneLimits
from planner.scene.mesh_header import header_face_count
from planner.scene.scene import Scene, ground_face_mask

log = logging.getLogger(__name__)


FORMATS = {".obj": "obj", ".ply": "ply", ".stl": "stl", ".off": "off", ".glb": "glb",
           ".gltf": "gltf"}
WRITE_FORMATS = {".obj": "obj", ".ply": "ply", ".stl": "stl", ".off": "off", ".glb": "glb",
                 "": "ply"}
_Y_UP = {".glb", ".gltf"}
_TEXT_FORMATS = {".obj", ".off", ".gltf"}
_Y_UP_TO_Z_UP = np.array([[1.0, 0, 0, 0], [0, 0, -1.0, 0], [0, 1.0, 0, 0], [0, 0, 0, 1.0]])
_DEGENERATE_AREA_M2 = 1e-10  # a face of smaller area is degenerate
_OPEN_VOLUME_FACTOR = 1e-6  # |signed volume| below this * area^1.5: an open sheet


def _looks_binary(data: bytes) -> bool:
    """True when the bytes are not text: NUL bytes, or over 1% control characters."""
    head = data[:65536]
    if b"\x00" in head:
        return True
    ctrl = sum(1 for c in head if c < 32 and c not in (9, 10, 12, 13))
    return ctrl > 0.01 * len(head)


def _supported(exts: dict[str, str]) -> str:
    return ", ".join(e for e in exts if e)


def _to_mesh(loaded: object, path: str, warnings: list[str]) -> trimesh.Trimesh:
    """Concatenate every triangle geometry of what trimesh loaded, transforms applied."""
    if isinstance(loaded, trimesh.Trimesh):
        return loaded
    if isinstance(loaded, trimesh.Scene):
        geoms = loaded.dump()
        meshes = [g for g in geoms if isinstance(g, trimesh.Trimesh) and len(g.faces)]
        dropped = len(geoms) - len(meshes)
        if dropped:
            warnings.append(f"ignored {dropped} non-mesh or empty geometries")
        if not meshes:
            raise MeshError(path, "contains no triangles (not a mesh, or a format error)")
        if len(meshes) > 1:
            warnings.append(f"concatenated {len(meshes)} geometries (transforms applied)")
        merged = trimesh.util.concatenate(meshes)
        if not isinstance(merged, trimesh.Trimesh):  # pragma: no cover
            raise MeshError(path, "cannot concatenate the geometries")
        return merged
    raise MeshError(path, f"contains no triangles (found a {type(loaded).__name__})")


def _orient_bodies(mesh: trimesh.Trimesh, ground_z: float) -> int:
    """Flip bodies whose signed volume (from a ground point below them) is negative; open
    mostly-horizontal sheets are turned up. Returns the number of faces flipped."""
    n_f = len(mesh.faces)
    labels = trimesh.graph.connected_component_labels(mesh.face_adjacency, node_count=n_f)
    n_l = int(labels.max()) + 1
    tri = mesh.triangles
    area = mesh.area_faces
    area_l = np.bincount(labels, weights=area, minlength=n_l)
    cen = tri.mean(axis=1)
    ref = np.column_stack([
        np.bincount(labels, weights=cen[:, 0] * area, minlength=n_l) / np.maximum(area_l, 1e-30),
        np.bincount(labels, weights=cen[:, 1] * area, minlength=n_l) / np.maximum(area_l, 1e-30),
        np.full(n_l, ground_z),
    ])
    rel = tri - ref[labels][:, None, :]
    vol_f = np.einsum("ij,ij->i", rel[:, 0], np.cross(rel[:, 1], rel[:, 2])) / 6.0
    vol_l = np.bincount(labels, weights=vol_f, minlength=n_l)
    open_l = np.abs(vol_l) <= _OPEN_VOLUME_FACTOR * area_l**1.5
    nz_l = np.bincount(labels, weights=mesh.face_normals[:, 2] * area, minlength=n_l)
    flip_l = np.where(open_l, nz_l < -0.5 * area_l, vol_l < 0)
    flip = flip_l[labels]
    if flip.any():
        faces = mesh.faces.copy()
        faces[flip] = faces[flip][:, ::-1]
        mesh.faces = faces
    return int(flip.sum())


def _repair(mesh: trimesh.Trimesh, path: str, warnings: list[str]) -> trimesh.Trimesh:
    n0 = len(mesh.faces)
    mesh.merge_vertices(merge_tex=True, merge_norm=True)  # positions only: UV seams merge
    keep = mesh.area_faces > _DEGENERATE_AREA_M2
    keep &= (mesh.faces[:, 0] != mesh.faces[:, 1]) & (mesh.faces[:, 1] != mesh.faces[:, 2])
    keep &= mesh.faces[:, 0] != mesh.faces[:, 2]
    n_degen = int((~keep).sum())
    if n_degen:
        mesh.update_faces(keep)
        warnings.append(f"removed {n_degen} degenerate faces")
    if len(mesh.faces) == 0:
        raise MeshError(path, f"all {n0} faces are degenerate (zero area)")
    uniq = np.zeros(len(mesh.faces), dtype=bool)
    uniq[mesh.unique_faces()] = True
    n_dup = int((~uniq).sum())
    if n_dup:
        mesh.update_faces(uniq)
        warnings.append(f"removed {n_dup} duplicate faces")
    mesh.remove_unreferenced_vertices()
    if not mesh.is_winding_consistent:
        n_fixed = _fix_winding(mesh)
        if n_fixed:
            warnings.append(f"made winding consistent ({n_fixed} faces flipped)")
    return mesh


def _has_directed_edge(faces: IntArray, u: IntArray,
                       v: IntArray) -> BoolArray:
    """(n,) bool: faces[i] contains the directed edge u[i] -> v[i]."""
    a, b, c = faces[:, 0], faces[:, 1], faces[:, 2]
    return ((a == u) & (b == v)) | ((b == u) & (c == v)) | ((c == u) & (a == v))


def _fix_winding(mesh: trimesh.Trimesh) -> int:
    """Make winding consistent inside each connected body: one breadth-first traversal of the
    face adjacency (scipy) from a virtual root joined to one face per body; a face is flipped
    relative to its parent when their shared edge runs the same way in both. Returns the number
    of faces flipped (orientation of whole bodies is settled later by ``_orient_bodies``)."""
    faces = np.asarray(mesh.faces, dtype=np.int64)
    n_f = len(faces)
    adj = np.asarray(mesh.face_adjacency, dtype=np.int64)
    if len(adj) == 0:
        return 0
    edges = np.asarray(mesh.face_adjacency_edges, dtype=np.int64)
    same_dir = (_has_directed_edge(faces[adj[:, 0]], edges[:, 0], edges[:, 1])
                == _has_directed_edge(faces[adj[:, 1]], edges[:, 0], edges[:, 1]))
    labels = trimesh.graph.connected_component_labels(adj, node_count=n_f)
    _, first = np.unique(labels, return_index=True)
    root = n_f
    rows = np.concatenate([adj[:, 0], adj[:, 1], np.full(len(first), root)])
    cols = np.concatenate([adj[:, 1], adj[:, 0], first])
    graph = coo_matrix((np.ones(len(rows)), (rows, cols)), shape=(n_f + 1, n_f + 1)).tocsr()
    order, pred = breadth_first_order(graph, root, directed=True, return_predecessors=True)
    # same_dir of each tree edge (pred[f], f), looked up by a sorted pair key
    span = np.int64(n_f + 1)
    pair_key = np.minimum(adj[:, 0], adj[:, 1]) * span + np.maximum(adj[:, 0], adj[:, 1])
    srt = np.argsort(pair_key)
    kids = order[1:]
    parents = pred[kids].astype(np.int64)
    tree = parents != root
    key = np.minimum(kids, parents) * span + np.maximum(kids, parents)
    pos = np.searchsorted(pair_key[srt], key[tree])
    edge_flip = np.zeros(len(kids), dtype=bool)
    edge_flip[tree] = same_dir[srt[pos]]
    flip_l = [False] * (n_f + 1)
    for f, p, e in zip(kids.tolist(), parents.tolist(), edge_flip.tolist(), strict=True):
        flip_l[f] = flip_l[p] ^ e
    flip = np.asarray(flip_l[:n_f], dtype=bool)
    if flip.any():
        new = faces.copy()
        new[flip] = new[flip][:, ::-1]
        mesh.faces = new
    return int(flip.sum())


def load_scene(path: str | os.PathLike[str], origin: GeoOrigin | None = None,
               ground_z_m: float | None = None, limits: SceneLimits | None = None,
               name: str | None = None) -> Scene:
    """Load a proxy mesh file as a Scene (see the module docstring for every rule).

    origin: geodetic position of the file's (0, 0, 0) (default: PX4 SITL home); ground_z_m: the
    ground height in file coordinates (None: detect and report); limits: size limits.
    Raises MeshError(path, reason).
    """
    org = origin or GeoOrigin()
    lim = limits or SceneLimits()
    p = Path(path)
    spath = str(path)
    if not p.exists():
        raise MeshError(spath, "file not found")
    if p.is_dir():
        raise MeshError(spath, "is a directory, not a mesh file")
    ext = p.suffix.lower()
    if ext not in FORMATS:
        raise MeshError(spath, f"unknown mesh format {ext or '(no extension)'!r}; "
                               f"supported: {_supported(FORMATS)}")
    try:
        stated = header_face_count(p, ext)
    except OSError as err:
        raise MeshError(spath, f"cannot read the file: {err.strerror or err}") from None
    if stated is not None and stated > lim.max_faces:
        raise MeshError(spath, f"its header states {stated} faces, more than the limit "
                               f"max_faces = {lim.max_faces} (refused before reading it)")
    try:
        data = p.read_bytes()
    except OSError as err:
        raise MeshError(spath, f"cannot read the file: {err.strerror or err}") from None
    if not data.strip():
        raise MeshError(spath, "file is empty")
    fmt = ext[1:].upper()
    if ext in _TEXT_FORMATS and _looks_binary(data):
        raise MeshError(spath, f"binary or corrupt content, not a text {fmt} file")
    try:
        loaded = trimesh.load(spath, file_type=FORMATS[ext], process=False)
    except (UnicodeDecodeError, ModuleNotFoundError):
        # trimesh falls back to text decoding (with an optional module) for unreadable bytes
        raise MeshError(spath, f"cannot parse as {fmt}: neither a valid binary nor a text "
                               f"{fmt} file") from None
    except Exception as err:  # trimesh raises many kinds for malformed files
        raise MeshError(spath, f"cannot parse as {fmt}: {type(err).__name__}: {err}") from None
    warnings: list[str] = []
    mesh = _to_mesh(loaded, spath, warnings)
    if len(mesh.faces) == 0:
        raise MeshError(spath, "contains no triangles (empty mesh, or not a valid "
                               f"{ext[1:].upper()} file)")
    if len(mesh.faces) > lim.max_faces:
        raise MeshError(spath, f"has {len(mesh.faces)} faces, more than the limit "
                               f"max_faces = {lim.max_faces}")
    verts = np.asarray(mesh.vertices, dtype=np.float64)
    bad = ~np.isfinite(verts).all(axis=1)
    if bad.any():
        raise MeshError(spath, f"{int(bad.sum())} of {len(verts)} vertices are NaN or infinite")
    if ext in _Y_UP:
        mesh.apply_transform(_Y_UP_TO_Z_UP)
        warnings.append("glTF is y-up: rotated to z-up")
    extent = mesh.bounds[1] - mesh.bounds[0]
    if float(extent.max()) > lim.max_extent_m:
        raise MeshError(spath, f"scene is {extent[0]:.0f} x {extent[1]:.0f} x {extent[2]:.0f} m, "
                               f"larger than the limit max_extent_m = {lim.max_extent_m:.0f} m")
    mesh = _repair(mesh, spath, warnings)
    mesh, ground, scene_origin, offset = _place(mesh, p, org, ground_z_m, lim, warnings)
    scene = Scene(
        name=name or p.stem,
        mesh=mesh,
        ground_z_m=ground,
        origin=scene_origin,
        offset_enu_m=offset,
        source=spath,
        sha256=hashlib.sha256(data).hexdigest(),
        default_launch_enu_m=None,
        ground_mask=ground_face_mask(mesh, ground, lim),
        warnings=tuple(warnings),
        load_origin=org,
        load_ground_z_m=ground_z_m,
    )
    for w in warnings:
        log.warning("%s: %s", spath, w)
    log.info("loaded %s: %d faces, bounds %s", spath, len(scene.mesh.faces),
             np.round(scene.bounds_m, 2).tolist())
    return scene


def _place(mesh: trimesh.Trimesh, p: Path, origin: GeoOrigin, ground_z_m: float | None,
           lim: SceneLimits, warnings: list[str]
           ) -> tuple[trimesh.Trimesh, float, GeoOrigin, FloatArray]:
    """Ground, recentring, orientation, origin. Returns (mesh, ground_z, origin, offset)."""
    spath = str(p)
    b = mesh.bounds
    detected = float(b[0, 2])
    offset = np.zeros(3)
    recentre = float(np.abs(b[:, :2]).max()) > lim.recentre_threshold_m
    if recentre:
        offset[:2] = np.round((b[0, :2] + b[1, :2]) / 2.0)
    if ground_z_m is not None:
        if not math.isfinite(ground_z_m):
            raise MeshError(spath, f"ground_z_m must be finite, got {ground_z_m}")
        offset[2] = ground_z_m
        if abs(ground_z_m - detected) > lim.ground_report_m:
            warnings.append(f"ground_z_m = {ground_z_m:.2f} m given, the lowest vertex is at "
                            f"z = {detected:.2f} m")
    elif float(np.abs(b[:, 2]).max()) > lim.recentre_threshold_m:
        offset[2] = detected
        recentre = True
    elif abs(detected) > lim.ground_report_m:
        warnings.append(f"ground detected at z = {detected:.2f} m, not 0 (heights are measured "
                        f"from it; set ground_z_m to move it to 0)")
    if recentre:
        warnings.append(f"very large coordinates (up to {float(np.abs(b).max()):.0f} m): "
                        f"recentred by offset_enu_m = {offset.tolist()}; the configured origin "
                        f"is taken as the position of the recentred (0, 0, 0)")
    if offset.any():
        mesh.apply_translation(-offset)
    ground = detected - float(offset[2])
    n_flip = _orient_bodies(mesh, ground)
    if n_flip:
        warnings.append(f"oriented bodies outward ({n_flip} faces flipped)")
    new_origin = origin
    if offset[2] != 0.0 and not recentre:
        lla = enu_to_geodetic(np.array([0.0, 0.0, offset[2]]), origin)
        try:
            new_origin = GeoOrigin(lat=float(lla[0]), lon=float(lla[1]), alt=float(lla[2]))
        except ValidationError:
            raise MeshError(spath, f"ground_z_m = {offset[2]} moves the origin to an "
                                   f"impossible altitude {float(lla[2]):.1f} m") from None
    if ground_z_m is not None:
        ground = 0.0
    return mesh, ground, new_origin, offset


def file_to_enu(scene: Scene) -> FloatArray:
    """(4, 4) homogeneous transform from the scene's mesh file coordinates to its ENU frame:
    [e, n, u, 1] = M @ [x, y, z, 1], M = [[R, -offset_enu_m], [0, 1]], R the glTF y-up to z-up
    rotation for .glb/.gltf, else the identity (built-in scenes: the identity)."""
    m = np.eye(4)
    if scene.source is not None and Path(scene.source).suffix.lower() in _Y_UP:
        m = _Y_UP_TO_Z_UP.copy()
    m[:3, 3] = -np.asarray(scene.offset_enu_m, dtype=np.float64)
    return m


def write_scene_mesh(scene: Scene, path: str | os.PathLike[str]) -> Path:
    """Write the scene mesh (scene coordinates, ground included), format by extension
    (.ply .obj .stl .off .glb; no extension: PLY). Atomic: a temporary file is renamed over
    ``path``, so an existing file is never left half-written."""
    p = Path(path)
    ext = p.suffix.lower()
    if ext not in WRITE_FORMATS:
        raise MeshError(str(p), f"cannot write format {ext!r}; supported: "
                                f"{_supported(WRITE_FORMATS)} (no extension: PLY)")
    if not p.parent.is_dir():
        raise MeshError(str(p), f"directory {str(p.parent)!r} does not exist")
    mesh = scene.mesh
    if ext in _Y_UP:
        mesh = mesh.copy()
        mesh.apply_transform(np.linalg.inv(_Y_UP_TO_Z_UP))
    data = mesh.export(file_type=WRITE_FORMATS[ext])
    blob = data.encode() if isinstance(data, str) else bytes(data)
    try:
        atomic.write_bytes(p, blob)
    except OSError as err:
        raise MeshError(str(p), f"cannot write: {err.strerror or err}") from None
    log.debug("wrote %s (%d faces)", p, len(mesh.faces))
    return p
