"""``reconfleet reconstruct PLAN_OR_MISSION_DIR [--scene S] [--scale F] [--no-dense] -o DIR``.

Renders the photos of a plan's captures (or of a mission directory's flown captures), runs the
reconstruction (COLMAP sparse with the known poses, OpenCV dense) and scores it against the true
mesh (daemon.reconstruct). Writes into DIR: ``images/``, ``sparse.ply``, ``dense.ply``,
``scores.json``, ``error.png`` and ``completeness.png``; prints the overall scores.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path
from typing import Any


def register(sub: Any) -> None:
    p = sub.add_parser("reconstruct",
                       help="render a plan's photos, reconstruct them and score the model")
    p.add_argument("source", help="plan file, or mission directory (captures.csv)")
    p.add_argument("--scene", default=None,
                   help="built-in scene or mesh path (default: the plan's scene)")
    p.add_argument("--scale", type=float, default=None,
                   help="image size factor of the 5472 x 3648 camera (default 0.25)")
    p.add_argument("--no-dense", action="store_true", help="score the sparse cloud only")
    p.add_argument("--buildings", default=None,
                   help="comma-separated building ids: score those only, with the photos that "
                   "see them (daemon.reconstruct.subset)")
    p.add_argument("--min-share", type=float, default=0.05,
                   help="with --buildings: share of their surface a photo must see (0.05)")
    p.add_argument("--max-features", type=int, default=None, help="SIFT features per photo")
    p.add_argument("--json", action="store_true", help="print scores.json")
    p.add_argument("-o", "--output", required=True, help="directory to write")
    p.set_defaults(func=cmd_reconstruct)


def cmd_reconstruct(args: argparse.Namespace) -> int:
    from daemon.reconstruct import (
        ReconstructError,
        ReconstructParams,
        intrinsics_for,
        load_source,
        reconstruct,
    )
    from daemon.reconstruct.figures import completeness_figure, error_figure
    from daemon.reconstruct.params import DenseParams, RenderParams, SparseParams
    from daemon.reconstruct.subset import views_seeing

    scene, views, camera, kind = load_source(args.source, args.scene)
    base = ReconstructParams()
    render = base.render if args.scale is None else RenderParams(
        **{**base.render.model_dump(), "scale": args.scale})
    dense = DenseParams(**{**base.dense.model_dump(), "enabled": not args.no_dense})
    sparse = base.sparse if args.max_features is None else SparseParams(
        **{**base.sparse.model_dump(), "max_features": args.max_features})
    params = ReconstructParams(render=render, sparse=sparse, dense=dense, score=base.score)
    out = Path(args.output)
    only: set[int] | None = None
    if args.buildings:
        try:
            only = {int(b) for b in args.buildings.split(",") if b.strip()}
        except ValueError as e:
            raise ReconstructError(f"--buildings: expected ids like 0,2: {e}") from e
        n_all = len(views)
        views = views_seeing(scene, views, only, intrinsics_for(camera, render.scale),
                             args.min_share, base.score)
        if not views:
            raise ReconstructError(f"no photo sees buildings {sorted(only)}")
        print(f"{len(views)} of {n_all} photos see buildings {sorted(only)}")
    res = reconstruct(scene, views, out, params, camera, only)
    title = f"{scene.name}: {Path(args.source).name} ({kind}, {len(views)} photos)"
    error_figure(res.evaluation, out / "error.png", title)
    completeness_figure(res.evaluation, out / "completeness.png", title)
    if args.json:
        print(json.dumps(res.summary, indent=1, default=float))
        return 0
    o = res.evaluation.scores.overall
    comp = "  ".join(f"C@{t * 100:.1f}cm {o[f'completeness_{t:.3f}']:.1%}"
                     for t in res.evaluation.scores.thresholds_m)
    print(f"wrote {out}: {len(views)} photos, {res.summary['n_sparse_points']} sparse / "
          f"{res.summary['n_dense_points']} dense points ({res.scored} scored); "
          f"error 90 / 95 {o['error_90_m'] * 100:.1f} / {o['error_95_m'] * 100:.1f} cm; {comp}")
    return 0
