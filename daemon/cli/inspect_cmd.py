"""``reconfleet inspect [SCENE] [-c CONFIG] [--json] [--png FILE]``: scene analysis.

Prepares a scene as the planner does (surface samples, safe space, candidate viewpoints, camera,
visibility) and reports: bounds, faces, surface points, candidates, d_max, the reconstructability
loss map of the scene before any view and the task locations with their loss values, plus the
coverage statistics of that (empty) state. ``--png`` draws the RLM heat map with the tasks over
the scene's top view (paper Figure 4); ``--json`` prints the same figures as JSON.

SCENE is a built-in name (demo, school, town, castle, tower, statue) or a mesh file; without
it, the config's ``scene.source``. The config (``-c``) gives the geodetic origin, the ground
height of a mesh file and every planner parameter.
"""

from __future__ import annotations

import argparse
import json
import logging
import os
import sys
import time
from pathlib import Path
from typing import Any

import numpy as np

from daemon.config import load_config
from daemon.errors import DaemonError

log = logging.getLogger(__name__)

VIS_PROBES = 200  # candidates probed for the "visible samples per candidate" figure


def register(subparsers: Any) -> None:
    p = subparsers.add_parser(
        "inspect",
        help="scene statistics, reconstructability loss map and task locations",
        description=__doc__.split("\n\n")[1] if __doc__ else None,
    )
    p.add_argument("scene", nargs="?", default=None,
                   help="built-in scene name or mesh file (default: the config's scene.source)")
    p.add_argument("-c", "--config", default=None, help="reconfleet config file (YAML)")
    p.add_argument("--json", action="store_true", help="print the figures as JSON")
    p.add_argument("--png", default=None, metavar="FILE", help="write the RLM picture here")
    p.set_defaults(func=run)


def inspect_scene(spec: str | None, config_path: str | None) -> tuple[dict[str, Any], Any]:
    """The inspect figures (a JSON-able dict) and what the picture needs."""
    from planner.recon import (
        Camera,
        ReconState,
        Visibility,
        candidate_viewpoints,
        lattice_spacing_m,
        loss_map,
        n_tasks_for,
        search_radii,
        select_tasks,
    )
    from planner.scene import SafeSpace, resolve_scene, sample_surface

    cfg = load_config(config_path)
    params = cfg.planner
    source = spec if spec is not None else cfg.scene.source
    t: dict[str, float] = {}
    t0 = time.perf_counter()
    scene = resolve_scene(source, cfg.scene.origin, cfg.scene.ground_z_m, params.scene_limits)
    t["load_s"] = time.perf_counter() - t0
    t0 = time.perf_counter()
    samples = sample_surface(scene, params.sampling)
    t["sampling_s"] = time.perf_counter() - t0
    t0 = time.perf_counter()
    space = SafeSpace(scene, params)
    t["safe_space_s"] = time.perf_counter() - t0
    t0 = time.perf_counter()
    cands = np.asarray(candidate_viewpoints(scene, space, params), dtype=np.float64)
    t["candidates_s"] = time.perf_counter() - t0
    camera = Camera(params.camera)
    vis = Visibility(scene.mesh, samples, camera)
    recon = ReconState(samples, camera, vis, params.recon)
    t0 = time.perf_counter()
    rng = np.random.default_rng(params.seed)
    probe = rng.choice(len(cands), size=min(VIS_PROBES, len(cands)), replace=False) if len(
        cands) else np.zeros(0, dtype=np.int64)
    vis_counts = [vis.candidates_visible(cands[i]).size for i in probe]
    best_c = [float(np.max(recon.query(cands[i])[0])) for i in probe]
    t["visibility_probe_s"] = time.perf_counter() - t0
    t0 = time.perf_counter()
    b = scene.bounds_m
    lmap = loss_map(samples, recon.h_prime, params.rlm, params.recon, camera.d_max_m,
                    extent_xy=b[:, :2])
    n_tasks = n_tasks_for(scene, params.rlm)
    tasks_xy, losses = select_tasks(lmap, n_tasks, camera.d_max_m)
    t["rlm_s"] = time.perf_counter() - t0
    d_ext, r_neib = search_radii(scene, params)
    is_ground = np.asarray(samples.is_ground, dtype=bool)
    report: dict[str, Any] = {
        "scene": {
            "name": scene.name,
            "source": scene.source,
            "sha256": scene.sha256,
            "bounds_m": np.round(b, 3).tolist(),
            "size_m": np.round(b[1] - b[0], 3).tolist(),
            "faces": len(scene.mesh.faces),
            "vertices": len(scene.mesh.vertices),
            "ground_z_m": scene.ground_z_m,
            "footprint_area_m2": round(scene.footprint_area_m2, 1),
            "large": bool(scene.is_large(params)),
            "origin": scene.origin.model_dump(),
            "warnings": list(scene.warnings),
        },
        "samples": {"count": len(is_ground), "ground": int(is_ground.sum()),
                    "buildings": int((~is_ground).sum())},
        "candidates": {
            "count": len(cands),
            "lattice_spacing_m": round(float(lattice_spacing_m(scene, params)), 3),
            "d_ext_m": d_ext,
            "r_neib_m": r_neib,
            "z_range_m": [round(float(cands[:, 2].min()), 2), round(float(cands[:, 2].max()), 2)]
            if len(cands) else None,
        },
        "camera": {
            "d_max_m": round(camera.d_max_m, 3),
            "hfov_deg": params.camera.hfov_deg,
            "vfov_deg": params.camera.vfov_deg,
            "max_incidence_deg": params.camera.max_incidence_deg,
            "n_directions": camera.n_directions,
        },
        "visibility_probe": {
            "candidates": len(probe),
            "median_visible_samples": float(np.median(vis_counts)) if vis_counts else 0.0,
            "median_best_c": float(np.median(best_c)) if best_c else 0.0,
        },
        "coverage": recon.stats(),
        "rlm": lmap.to_dict(),
        "tasks": [
            {"x_m": round(float(xy[0]), 2), "y_m": round(float(xy[1]), 2),
             "loss": round(float(v), 2)}
            for xy, v in zip(tasks_xy, losses, strict=True)
        ],
        "n_tasks_rule": n_tasks,
        "timings_s": {k: round(v, 3) for k, v in t.items()},
    }
    fig = (lmap, scene, tasks_xy, losses, camera.d_max_m)
    return report, fig


def _print_text(r: dict[str, Any]) -> None:
    s, c, cam = r["scene"], r["candidates"], r["camera"]
    lines = [
        f"scene {s['name']}" + (f" ({s['source']})" if s["source"] else " (built-in)"),
        f"  bounds     {s['bounds_m'][0]} .. {s['bounds_m'][1]} m  "
        f"(size {s['size_m'][0]:.0f} x {s['size_m'][1]:.0f} x {s['size_m'][2]:.0f} m)",
        f"  faces      {s['faces']}   footprint {s['footprint_area_m2']:.0f} m^2 "
        f"({'large' if s['large'] else 'small'} scene)",
        f"  samples    {r['samples']['count']} ({r['samples']['buildings']} buildings, "
        f"{r['samples']['ground']} ground)",
        f"  candidates {c['count']} (lattice {c['lattice_spacing_m']} m, d_ext {c['d_ext_m']} m, "
        f"r_neib {c['r_neib_m']} m)",
        f"  camera     d_max {cam['d_max_m']} m, FOV {cam['hfov_deg']} x {cam['vfov_deg']} deg, "
        f"{cam['n_directions']} directions",
        f"  visibility median {r['visibility_probe']['median_visible_samples']:.0f} samples per "
        f"candidate ({r['visibility_probe']['candidates']} probed)",
        f"  coverage   {r['coverage']['coverage_fraction']:.3f} (h' >= 12), mean h' "
        f"{r['coverage']['mean_h_prime']:.2f}, {int(r['coverage']['n_views'])} views",
        f"  RLM        {r['rlm']['shape'][0]} x {r['rlm']['shape'][1]} cells of "
        f"{r['rlm']['r0_m']:g} m, r1 {r['rlm']['r1_m']:.1f} m, max {r['rlm']['max']:.0f}",
        f"  tasks      {len(r['tasks'])} (N_t = {r['n_tasks_rule']}, spacing > d_max)",
    ]
    for k, task in enumerate(r["tasks"]):
        lines.append(f"    T{k + 1:<2} ({task['x_m']:8.1f}, {task['y_m']:8.1f})  "
                     f"loss {task['loss']:.0f}")
    for w in s["warnings"]:
        lines.append(f"  warning: {w}")
    print("\n".join(lines))


def run(args: argparse.Namespace) -> int:
    if args.png:
        parent = Path(args.png).resolve().parent
        if not parent.is_dir():  # fail before the (long) preparation
            raise DaemonError(f"{args.png}: cannot write the picture (no directory {parent})")
    report, fig = inspect_scene(args.scene, args.config)
    if args.png:
        from daemon.reports.fig_inspect import write_inspect_png

        lmap, scene, tasks_xy, losses, d_max = fig
        write_inspect_png(args.png, lmap, scene.buildings_mesh, tasks_xy, losses,
                          f"{scene.name}: reconstructability loss map and tasks", d_max)
        report["png"] = str(args.png)
    try:
        if args.json:
            print(json.dumps(report, indent=2))
        else:
            _print_text(report)
            if args.png:
                print(f"  picture    {args.png}")
        sys.stdout.flush()
    except BrokenPipeError:  # output piped into head & co.
        sys.stdout = open(os.devnull, "w")  # noqa: SIM115 - keep interpreter exit quiet
    return 0
