"""What a re-plan returns (``ReplanResult``, planner.mission.replan), the error of one that
cannot be made safe (``ReplanError``), and the result's check on its own (``validate``:
continuity at the splice, limits, exact pairwise separation from the splice on, keep-out
distance, clearance)."""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from planner.arrays import FloatArray
from planner.errors import PlanningError
from planner.io.planfile import Capture
from planner.mission.separation import min_clearance, min_separation
from planner.search.kernels import Keepout, column_distance
from planner.traj.trajectory import PiecewiseQuintic

CONTINUITY_TOL = 1e-6  # metres, m/s, m/s^2: "exactly" at the splice


class ReplanError(PlanningError):
    """No safe re-plan (the fleet keeps today's behaviour: it pauses)."""


@dataclass
class ReplanResult:
    """New trajectories of the remaining vehicles; every one equals the old plan before
    ``t_splice_s`` and starts exactly at the predicted state there (``splice``)."""

    t_splice_s: float
    trajectories: dict[str, PiecewiseQuintic]  # whole trajectory, old before the splice
    captures: dict[str, list[Capture]]  # every capture of the vehicle after the splice
    end_before_s: float  # mission end of the plan (all vehicles)
    end_after_s: float
    coverage_full: float  # the full fleet's plan
    coverage_without: float | None  # taken + the remaining vehicles' own plans (if asked)
    coverage_reachable: float  # with the re-plan
    coverage_done: float | None  # captures taken (or due before the splice) only (if asked)
    new_captures: dict[str, int]
    kept_until_s: dict[str, float]
    min_separation_m: float
    min_keepout_m: float
    min_clearance_m: float
    expansions: int
    compute_s: float
    stop_reason: str
    dropped: list[str] = field(default_factory=list)
    compute_cpu_s: float = 0.0  # CPU time of the process that made it (compute_s: wall)

    @property
    def added_time_s(self) -> float:
        return self.end_after_s - self.end_before_s

    def summary(self) -> dict[str, Any]:
        """JSON-ready figures (events, status)."""
        r = 3
        return {"t_splice_s": round(self.t_splice_s, r),
                "added_time_s": round(self.added_time_s, 1),
                "end_before_s": round(self.end_before_s, 1),
                "end_after_s": round(self.end_after_s, 1),
                "coverage_full": round(self.coverage_full, 4),
                "coverage_without": None if self.coverage_without is None
                else round(self.coverage_without, 4),
                "coverage_reachable": round(self.coverage_reachable, 4),
                "coverage_done": None if self.coverage_done is None
                else round(self.coverage_done, 4),
                "new_captures": dict(self.new_captures),
                "kept_until_s": {k: round(v, 2) for k, v in self.kept_until_s.items()},
                "min_separation_m": round(self.min_separation_m, 2),
                "min_keepout_m": round(self.min_keepout_m, 2),
                "min_clearance_m": round(self.min_clearance_m, 2),
                "expansions": self.expansions, "compute_s": round(self.compute_s, 2),
                "compute_cpu_s": round(self.compute_cpu_s, 2),
                "stop_reason": self.stop_reason, "dropped": list(self.dropped),
                "vehicles": sorted(self.trajectories)}


def validate(res: ReplanResult, parts: dict[str, PiecewiseQuintic],
              states: Mapping[str, tuple[FloatArray, FloatArray, FloatArray]], prep: Any,
              drop_kos: Sequence[Keepout], launch_kos: dict[str, Keepout]) -> None:
    """The re-plan on its own: continuity at the splice, limits, separation (exact, from the
    splice on), keep-out distance, clearance. Raises ReplanError naming what fails."""
    sf = prep.params.safety
    need = sf.d_safe_m + sf.separation_margin_m
    problems: list[str] = []
    ts = res.t_splice_s
    for vid, t in parts.items():
        got = (t.position(ts), t.derivative(ts, 1), t.derivative(ts, 2))
        for name, g, w in zip(("position", "velocity", "acceleration"), got, states[vid],
                              strict=True):
            jump = float(np.max(np.abs(np.asarray(g) - np.asarray(w))))
            if jump > CONTINUITY_TOL:
                problems.append(f"{vid}: {name} jumps by {jump:.2e} at the splice")
        problems += [f"{vid}: {p}" for p in t.check_limits(prep.params.limits, rtol=1e-3)]
        vmax = max(t.max_speed_mps(), 1e-3)
        n = max(2, math.ceil(vmax * (t.duration_s - ts) / 0.1) + 1)
        pts = t.position(np.linspace(ts, t.duration_s, n))
        kos = list(drop_kos) + [k for j, k in launch_kos.items() if j != vid]
        dk = float(column_distance(pts, kos).min())  # inf without a column
        res.min_keepout_m = min(res.min_keepout_m, dk)
        if dk < need:
            problems.append(f"{vid}: {dk:.2f} m from a keep-out column (< {need:g} m)")
        clr = min_clearance(t, prep.space.clearance_m, float(prep.space.error_bound_m),
                            t_start_s=ts).d_min_m
        res.min_clearance_m = min(res.min_clearance_m, clr)
        if clr < sf.d_clear_m - 0.1:
            problems.append(f"{vid}: clearance {clr:.2f} m < d_clear {sf.d_clear_m:g} m")
    ids = sorted(parts)
    for i, a in enumerate(ids):
        for b in ids[i + 1:]:
            d = min_separation(parts[a], parts[b], t_start_s=ts).d_min_m
            res.min_separation_m = min(res.min_separation_m, d)
            if d < need:
                problems.append(f"{a}-{b}: {d:.2f} m apart (< d_safe + margin {need:g} m)")
    if problems:
        raise ReplanError("the re-plan is not safe: " + "; ".join(problems))


__all__ = ["CONTINUITY_TOL", "ReplanError", "ReplanResult", "validate"]
