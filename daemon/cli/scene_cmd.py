"""``reconfleet scene NAME -o FILE``: write a built-in procedural scene as a mesh file.

NAME is one of demo, school, town, castle, tower, statue (seeded, deterministic; ground plane
included; metres, z up, local ENU). The format follows FILE's extension: .ply .obj .stl .off
.glb (no extension: PLY). ``--list`` prints the built-in names with their size.
"""

from __future__ import annotations

import argparse
from typing import Any


def register(subparsers: Any) -> None:
    p = subparsers.add_parser(
        "scene",
        help="write a built-in scene (demo, school, town, castle, tower, statue) as a mesh file",
        description=__doc__.split("\n\n")[1] if __doc__ else None,
    )
    p.add_argument("name", nargs="?", default=None, help="built-in scene name")
    p.add_argument("-o", "--output", metavar="FILE", help="mesh file to write")
    p.add_argument("--seed", type=int, default=0, help="layout seed (default 0)")
    p.add_argument("--list", action="store_true", help="list the built-in scenes")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from planner.errors import SceneError
    from planner.scene import SCENE_NAMES, build_scene, write_scene_mesh

    if args.list:
        for name in SCENE_NAMES:
            s = build_scene(name)
            b = s.bounds_m
            print(f"{name:8s} {b[1, 0] - b[0, 0]:.0f} x {b[1, 1] - b[0, 1]:.0f} m, "
                  f"top {b[1, 2]:.1f} m, {len(s.mesh.faces)} faces")
        return 0
    if args.name is None:
        raise SceneError(f"scene: give a scene name ({', '.join(SCENE_NAMES)}) and -o FILE")
    if not args.output:
        raise SceneError("scene: give the output file with -o FILE")
    scene = build_scene(args.name, seed=args.seed)
    path = write_scene_mesh(scene, args.output)
    b = scene.bounds_m
    print(f"wrote {args.name} to {path}: {len(scene.mesh.faces)} faces, "
          f"{b[1, 0] - b[0, 0]:.0f} x {b[1, 1] - b[0, 1]:.0f} m, top {b[1, 2]:.1f} m, "
          f"sha256 {scene.sha256[:16]}")
    return 0
