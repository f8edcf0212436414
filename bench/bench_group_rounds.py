"""Where a plan's rounds spend mission time, search by search (the group rounds of
``recon.group_stop`` against the normal ones): a probe, not a yardstick.

    nice -n 10 .venv/bin/python bench/bench_group_rounds.py castle [--set recon.group_stop=true]
        [--json-out FILE]

Plans the scene (3 vehicles) with the given overrides and records, for every search the outer
loop applies (``planner.mission.outer_loop.apply_search``, wrapped for this run only): the
vehicle, its round, whether it was a round of group tasks (``GroupRule.searched`` was called for
it), the flight time it added (the track's end time before and after), the straight distance from
its start to its end, the views it committed (before the plan's capture pruning), its hops,
expansions and whether it reached its task. Prints one line per round and a summary of normal and
group rounds (vehicle-seconds per committed view, net progress in m/s), with the plan's
per-vehicle mission times.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path
from typing import Any

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
from bench_plan import _params, parse_sets  # bench/ is on sys.path: the script directory


def probe(scene_name: str, update: dict[str, dict[str, Any]], n_uavs: int = 3
          ) -> dict[str, Any]:
    """The records of every applied search of one planning run (module docstring)."""
    import numpy as np

    import planner.mission.outer_loop as ol
    from planner.mission import GroupRule
    from planner.scene import build_scene

    recs: list[dict[str, Any]] = []
    flag = {"group": False}
    apply0, searched0 = ol.apply_search, GroupRule.searched

    def apply(tr: Any, res: Any, prep: Any, *a: Any, **k: Any) -> Any:
        t0, p0, n0 = tr.t_end, tr.pos.copy(), prep.recon.n_views
        out = apply0(tr, res, prep, *a, **k)
        recs.append({"vid": tr.vid, "t0_s": t0, "dt_s": tr.t_end - t0,
                     "net_m": float(np.linalg.norm(tr.pos - p0)),
                     "views": prep.recon.n_views - n0, "reached": bool(res.reached),
                     "applied": bool(out), "group": flag["group"], "hops": len(res.steps),
                     "expansions": res.expansions})
        flag["group"] = False
        return out

    def searched(self: Any, task: int, h_prime: Any) -> None:
        flag["group"] = True
        searched0(self, task, h_prime)

    def progress(d: dict[str, Any]) -> None:
        if d["message"].startswith(f"round {d['round']}: ") and recs and "round" not in recs[-1]:
            recs[-1]["round"] = d["round"]
            recs[-1]["coverage"] = d["coverage"]

    params = _params(update)
    ol.apply_search, GroupRule.searched = apply, searched  # type: ignore[assignment,method-assign]
    try:
        plan = ol.plan_mission(build_scene(scene_name), params, n_uavs, None, params.seed,
                               progress)
    finally:
        ol.apply_search, GroupRule.searched = apply0, searched0  # type: ignore[method-assign]
    return {"scene": scene_name, "update": update, "searches": recs,
            "vehicle_time_s": [v.trajectory.duration_s for v in plan.vehicles],
            "n_views": plan.metrics["n_views"], "stop_reason": plan.metrics.get("stop_reason")}


def summary(out: dict[str, Any]) -> str:
    recs = out["searches"]
    lines = [f"{out['scene']} {out['update']}: {out['n_views']} photos, vehicle times "
             + " / ".join(f"{t:.0f}" for t in out["vehicle_time_s"]) + f" s ({out['stop_reason']})"]
    rounds: dict[Any, list[dict[str, Any]]] = {}
    for r in recs:
        rounds.setdefault(r.get("round"), []).append(r)
    for rnd, rs in rounds.items():
        per: dict[str, float] = {}
        for r in rs:
            per[r["vid"]] = per.get(r["vid"], 0.0) + r["dt_s"]
        lines.append(f"  round {rnd}{' (group)' if any(r['group'] for r in rs) else ''}: "
                     f"{len(rs)} searches, " + ", ".join(f"{k} {v:.0f} s" for k, v in per.items())
                     + f", {sum(r['views'] for r in rs)} views, "
                     f"{sum(r['reached'] for r in rs)}/{len(rs)} reached")
    for name, rs in (("normal", [r for r in recs if not r["group"]]),
                     ("group", [r for r in recs if r["group"]])):
        dt = sum(r["dt_s"] for r in rs)
        views = sum(r["views"] for r in rs)
        if rs and dt > 0:
            lines.append(f"  {name} rounds: {len(rs)} searches, {dt:.0f} vehicle-s, {views} "
                         f"views ({dt / max(views, 1):.1f} s per view), net progress "
                         f"{sum(r['net_m'] for r in rs) / dt:.2f} m/s")
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("scene")
    ap.add_argument("--uavs", type=int, default=3)
    ap.add_argument("--set", action="append", default=[], metavar="MODEL.FIELD=VALUE")
    ap.add_argument("--json-out", default=None)
    a = ap.parse_args(argv)
    update = parse_sets(a.set)
    out = probe(a.scene, update, a.uavs)
    print(summary(out))
    if a.json_out:
        Path(a.json_out).write_text(json.dumps(out, indent=1))
    return 0


if __name__ == "__main__":
    sys.exit(main())
