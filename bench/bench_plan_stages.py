"""Where one plan's calling thread spends its CPU, stage by stage, without cProfile (issue 13
part 2, planning time): the planner's stage functions are wrapped with ``time.thread_time``
counters on the calling thread only (a call inside another wrapped call of the same name is
not counted twice; the gain worker thread's calls are not counted), so the figures are
inclusive per stage and carry only the wrappers' ~1 us a call, where cProfile charges every
Python call a few microseconds (h-pair13: 1.7 s for 62 000 calls that take 0.07 s).

    .venv/bin/python bench/bench_plan_stages.py town
    PYTHONPATH=/work/main .venv/bin/python bench/bench_plan_stages.py town   # another tree

Prints one JSON line (wall, process CPU, calling-thread CPU, load, voluntary context switches,
photos), then one line per stage: calls, calling-thread CPU s, wall s (wall includes waits for
the GIL and the worker). The plan itself is the planner's: the wrappers change no value.
"""

from __future__ import annotations

import argparse
import importlib
import json
import os
import resource
import sys
import threading
import time
from collections import defaultdict
from collections.abc import Callable
from pathlib import Path
from typing import Any

ROOT = Path(__file__).resolve().parents[1]
if "PYTHONPATH" not in os.environ:  # else the tree PYTHONPATH names (e.g. main, to compare)
    sys.path.insert(0, str(ROOT))

#: module:function or module:Class.method of every stage timed
STAGES = [
    "planner.mission.prep:prepare",
    "planner.search.hybrid_astar:PathSearch.search",
    "planner.search.hybrid_astar:PathSearch._safe_moves",
    "planner.search.hybrid_astar:PathSearch._neighbours",
    "planner.search.hops:hop_moves",
    "planner.search.safety:SafetyChecker.check",
    "planner.search.gain_ahead:GainsAhead.collect",
    "planner.search.gain_ahead:GainsAhead.submit",
    "planner.search.contributions:ContributionCache.best_direction",
    "planner.search.contributions:ContributionCache.prefetch",
    "planner.search.contributions:ContributionCache.invalidate",
    "planner.mission.legs:apply_search",
    "planner.mission.legs:_hover_safe_prefix",
    "planner.traj.refit:refit",
    "planner.traj.refit:mid_captures",
    "planner.recon.capture_gain:capture_gain",
    "planner.recon.reconstructability:ReconState.commit",
    "planner.recon.reconstructability:ReconState.query",
    "planner.recon.reconstructability:ReconState.marginal_gain",
    "planner.recon.pair_weights:pair_weights",
    "planner.mission.plan_assembly:assemble_plan",
    "planner.mission.plan_assembly:return_legs",
    "planner.mission.prune_captures:prune_captures",
    "planner.mission.prune_captures:recon_of",
    "planner.yardstick.evaluate:measure_plan",
    "planner.yardstick.evaluate:plan_metrics",
    "planner.mission.round_tasks:round_sequences",
    "planner.mission.round_tasks:round_task_points",
    "planner.alloc.allocation:allocate",
    "planner.mission.track:Track.timeline",
    "planner.mission.track:Track.energy",
    "planner.recon.visibility:Visibility.view_set",
    "planner.recon.visibility:Visibility.prefetch",
    "planner.recon.camera:Camera.in_fov",
]

#: modules the plan imports lazily, imported first so that their references can be wrapped
LAZY = ["planner.mission.prep", "planner.mission.legs", "planner.mission.plan_assembly",
        "planner.mission.prune_captures", "planner.mission.round_tasks",
        "planner.alloc.allocation", "planner.yardstick.evaluate", "planner.recon.capture_gain",
        "planner.traj.refit", "planner.mission.balance", "planner.mission.group_rule",
        "planner.recon.rlm", "planner.recon.tasks3d", "planner.search.kernel_warmup"]


class StageTimes:
    """Calls, calling-thread CPU and wall per stage name."""

    def __init__(self) -> None:
        self.main = threading.get_ident()
        self.acc: dict[str, list[float]] = defaultdict(lambda: [0, 0.0, 0.0])
        self.depth: dict[str, int] = defaultdict(int)

    def wrap(self, name: str, fn: Callable[..., Any]) -> Callable[..., Any]:
        def timed(*a: Any, **k: Any) -> Any:
            if threading.get_ident() != self.main or self.depth[name]:
                return fn(*a, **k)
            self.depth[name] += 1
            t0, w0 = time.thread_time(), time.perf_counter()
            try:
                return fn(*a, **k)
            finally:
                r = self.acc[name]
                r[0] += 1
                r[1] += time.thread_time() - t0
                r[2] += time.perf_counter() - w0
                self.depth[name] -= 1
        timed.__wrapped__ = fn  # type: ignore[attr-defined]
        return timed

    def install(self, specs: list[str]) -> None:
        """Wrap each stage where it is defined and wherever a planner module imported it."""
        for spec in specs:
            mod, attr = spec.split(":")
            m = importlib.import_module(mod)
            if "." in attr:
                cls_name, meth = attr.split(".")
                cls = getattr(m, cls_name)
                setattr(cls, meth, self.wrap(attr, cls.__dict__[meth]))
                continue
            fn = getattr(m, attr)
            w = self.wrap(attr, fn)
            for mm in list(sys.modules.values()):
                if getattr(mm, "__name__", "").startswith(("planner", "daemon")):
                    for k, v in list(vars(mm).items()):
                        if v is fn:
                            setattr(mm, k, w)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("scene", nargs="?", default="town")
    ap.add_argument("--uavs", type=int, default=3)
    args = ap.parse_args(argv)
    from planner.mission import plan_mission
    from planner.params import PlannerParams
    from planner.scene import build_scene

    for mod in LAZY:
        importlib.import_module(mod)
    times = StageTimes()
    times.install(STAGES)
    params = PlannerParams()
    scene = build_scene(args.scene)
    t0, c0, m0 = time.monotonic(), time.process_time(), time.thread_time()
    ru0 = resource.getrusage(resource.RUSAGE_SELF)
    plan = plan_mission(scene, params, args.uavs, None, params.seed, None)
    wall, cpu = time.monotonic() - t0, time.process_time() - c0
    main_cpu = time.thread_time() - m0
    ru1 = resource.getrusage(resource.RUSAGE_SELF)
    print(json.dumps({"scene": args.scene, "wall_s": round(wall, 2), "cpu_s": round(cpu, 2),
                      "main_cpu_s": round(main_cpu, 2), "load": os.getloadavg()[0],
                      "nvcsw": ru1.ru_nvcsw - ru0.ru_nvcsw,
                      "photos": sum(len(v.captures) for v in plan.vehicles)}))
    for k, (n, c, w) in sorted(times.acc.items(), key=lambda kv: -kv[1][1]):
        print(f"{k:40s} {int(n):7d} calls  cpu {c:7.2f} s  wall {w:7.2f} s")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
