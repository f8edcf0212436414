"""Planning speed with the plan held fixed (issue 13, part 2): CPU and wall time of one
``plan_mission`` on a built-in scene, and the plan written as JSON so two code versions (or two
worker counts) can be compared byte for byte.

    .venv/bin/python bench/bench_plan_speed.py castle --out /tmp/castle.json
    .venv/bin/python bench/bench_plan_speed.py castle --out /tmp/c2.json --set search.workers=2
    .venv/bin/python bench/bench_plan_speed.py --compare /tmp/castle.json /tmp/c2.json
    .venv/bin/python bench/bench_plan_speed.py castle --profile /tmp/castle.prof

``--compare`` prints whether the two plans' trajectories and captures are identical (bytes), and
otherwise the largest difference of any number in them. Wall time is reported beside the load
(``os.getloadavg``), CPU time as ``time.process_time`` plus the CPU time of finished child
processes (a worker pool's) from ``resource.getrusage(RUSAGE_CHILDREN)``; ``main_cpu_s`` is the
calling thread's own CPU time (``time.thread_time``): with ``search.gain_threads`` 2 the
planning work is shared with a worker thread, and on an idle 2-core machine the wall time is
at least this (the critical path), whatever the load when measured.
"""

from __future__ import annotations

import argparse
import json
import os
import resource
import sys
import time
from pathlib import Path
from typing import Any

ROOT = Path(__file__).resolve().parents[1]
if "PYTHONPATH" not in os.environ:  # else the tree PYTHONPATH names (e.g. main, to compare)
    sys.path.insert(0, str(ROOT))

PLAN_KEYS = ("vehicles",)  # what must not change: every vehicle's trajectory and captures


def _children_cpu_s() -> float:
    r = resource.getrusage(resource.RUSAGE_CHILDREN)
    return r.ru_utime + r.ru_stime


def _set(params: Any, assignments: list[str]) -> Any:
    for a in assignments:
        key, value = a.split("=", 1)
        model, field = key.split(".", 1)
        sub = getattr(params, model)
        params = params.model_copy(update={model: sub.model_copy(
            update={field: json.loads(value)})})
    return params


def plan_once(scene_name: str, n_uavs: int, assignments: list[str], out: str | None,
              profile: str | None) -> dict[str, Any]:
    from planner.io import plan_to_json
    from planner.mission import plan_mission
    from planner.params import PlannerParams
    from planner.scene import build_scene

    params = _set(PlannerParams(), assignments)
    scene = build_scene(scene_name)
    t0, c0, k0 = time.monotonic(), time.process_time(), _children_cpu_s()
    m0 = time.thread_time()
    if profile:
        import cProfile

        prof = cProfile.Profile(time.thread_time)  # the calling thread's CPU only
        plan = prof.runcall(plan_mission, scene, params, n_uavs, None, params.seed, None)
        prof.dump_stats(profile)
    else:
        plan = plan_mission(scene, params, n_uavs, None, params.seed, None)
    wall = time.monotonic() - t0
    main_cpu = time.thread_time() - m0
    cpu = time.process_time() - c0
    child = _children_cpu_s() - k0
    if out:
        Path(out).write_text(plan_to_json(plan))
    return {"scene": scene_name, "wall_s": round(wall, 2), "cpu_s": round(cpu, 2),
            "main_cpu_s": round(main_cpu, 2),
            "children_cpu_s": round(child, 2), "load": os.getloadavg()[0],
            "photos": sum(len(v.captures) for v in plan.vehicles),
            "rounds": plan.metrics.get("rounds"), "set": assignments}


def _numbers(x: Any, path: str = "") -> list[tuple[str, Any]]:
    if isinstance(x, dict):
        return [n for k in sorted(x) for n in _numbers(x[k], f"{path}.{k}")]
    if isinstance(x, list):
        return [n for i, v in enumerate(x) for n in _numbers(v, f"{path}[{i}]")]
    return [(path, x)]


def compare(a_path: str, b_path: str) -> bool:
    a = json.loads(Path(a_path).read_text())
    b = json.loads(Path(b_path).read_text())
    sa = json.dumps([a[k] for k in PLAN_KEYS], sort_keys=True)
    sb = json.dumps([b[k] for k in PLAN_KEYS], sort_keys=True)
    if sa == sb:
        print(f"identical: vehicles (trajectories, captures) of {a_path} and {b_path}")
        return True
    na, nb = _numbers([a[k] for k in PLAN_KEYS]), _numbers([b[k] for k in PLAN_KEYS])
    if len(na) != len(nb) or any(p != q for (p, _), (q, _) in zip(na, nb, strict=True)):
        print(f"DIFFERENT structure: {len(na)} vs {len(nb)} leaves")
        return False
    worst = max(((abs(float(x) - float(y)), p) for (p, x), (_, y) in zip(na, nb, strict=True)
                 if isinstance(x, (int, float)) and isinstance(y, (int, float))),
                default=(0.0, ""))
    print(f"DIFFERENT values: largest difference {worst[0]:.3g} at {worst[1]}")
    return False


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("scene", nargs="?", default="castle")
    ap.add_argument("--uavs", type=int, default=3)
    ap.add_argument("--set", action="append", default=[], metavar="MODEL.FIELD=JSON")
    ap.add_argument("--out", default=None, help="write the plan JSON here")
    ap.add_argument("--profile", default=None, help="write cProfile stats here")
    ap.add_argument("--compare", nargs=2, metavar=("A", "B"), default=None)
    args = ap.parse_args(argv)
    if args.compare:
        return 0 if compare(*args.compare) else 1
    print(json.dumps(plan_once(args.scene, args.uavs, args.set, args.out, args.profile)))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
