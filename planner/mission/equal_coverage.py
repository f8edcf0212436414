"""Photos at equal coverage (issue 13, part 2: "no more photos than TSP for the same coverage").

A plan that covers more than another method spends photos on the difference, so its photo count
alone does not say whether it needs more photos *for the same coverage*. ``photos_at_coverage``
prunes a plan's photos down to a given share of the planner's own surface samples at
h' >= good_h (another method's share on the same samples, e.g. TSP's
``evaluate_plan(plan)["coverage"]``) with the coverage objective of
planner.mission.prune_captures (``prune_objective`` "coverage", slack 0: the photos that uncover
the fewest samples go first, every photo keeps its match partners), and counts what is left.
Only the planner's samples are used (never the held-out ones of planner.yardstick.holdout),
the same samples for both methods (the plans' default ``SamplingParams``); the held-out figures of
the pruned set are the honest check that "the same coverage" on the planner's samples is the
same on fresh ones (docs/benchmarks.md, Part 2: on castle it is not, the coverage objective
fits the planner's samples).

It is a measurement, not a planning step: the plan's own photos are not changed.
"""

from __future__ import annotations

from typing import Any

from planner.io.planfile import Capture
from planner.mission.prune_captures import PruneReport, prune_captures
from planner.params import PlannerParams


def photos_at_coverage(vehicles: list[list[Capture]], scene: Any, params: PlannerParams,
                       coverage: float) -> tuple[list[list[Capture]], PruneReport]:
    """The photos of every vehicle (time order kept) pruned down to ``coverage`` (share of the
    planner's samples of ``scene`` under ``params`` at h' >= good_h, in [0, 1]) and the pass's
    report; a plan already at or below it keeps every photo."""
    from planner.mission.prep import build_recon

    if not 0.0 <= coverage <= 1.0:
        raise ValueError(f"coverage must be a share in [0, 1], got {coverage!r}")
    _, camera, visibility, _ = build_recon(scene, params)
    sp = params.search.model_copy(update={"prune_objective": "coverage", "prune_slack_h": 0.0})
    return prune_captures(vehicles, camera, visibility, params.recon, sp, min_coverage=coverage)


__all__ = ["photos_at_coverage"]
