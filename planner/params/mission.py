"""The mission-level models: the task allocation by particle swarm (``AllocationParams``, paper
3.2, eq. 10) and the re-plan when a vehicle drops out (``ReplanParams``,
planner.mission.replan).
"""

from __future__ import annotations

from pydantic import Field

from planner.params.base import _Model

__all__ = ["AllocationParams", "ReplanParams"]


class AllocationParams(_Model):
    """Task allocation by particle swarm (paper 3.2, eq. 10)."""

    k4: float = 0.2
    k5: float = 0.8
    k6: float = 0.1
    n_particles: int = Field(40, ge=2)
    iterations: int = Field(150, ge=1)
    stall_iterations: int | None = Field(
        None, ge=1, description="stop the PSO once its best cost has not improved (by more "
        "than planner.alloc.allocation.STALL_FTOL of itself) for this many iterations in a row "
        "(pyswarms' ftol / ftol_iter); None: always ``iterations``")
    c1: float = 0.5
    c2: float = 0.3
    w: float = 0.9
    every_vehicle_busy: bool | None = Field(
        None, description="no vehicle left without a task after the PSO when there are enough "
        "(planner.alloc.allocation.every_vehicle_busy; None: on tall scenes only, False: never)")


class ReplanParams(_Model):
    """Re-planning the remaining vehicles when one drops out (planner.mission.replan).

    Each remaining vehicle keeps its own planned path from the splice time up to its last own
    capture (cut ``keep_brake_margin_s`` before it would come within the planned separation of
    the dropped vehicle's keep-out column), then a C2 bridge and new searches (RLM tasks from
    the coverage still missing, PSO allocation among the remaining vehicles) until the full
    plan's coverage is reached again or a budget ends, then the return legs. The work budget
    (``max_expansions_total``) is small so that the re-plan is ready within the splice lead; a
    re-plan stopped by it is refined by a second one with ``refine_max_expansions_total``
    (fleet.mission.refine).
    """

    max_rounds: int = Field(4, ge=1, description="RLM / allocation rounds of the re-plan")
    max_expansions_total: int = Field(
        60, ge=1, description="search expansions over the whole re-plan (its work budget, no "
        "search beyond it): sized so that a school re-plan takes about 3 s CPU, within the 4 s "
        "splice lead on an idle machine (docs/benchmarks.md); the refinement does the rest")
    refine_max_expansions_total: int | None = Field(
        1500, ge=1, description="the work budget of the refinement that follows a re-plan "
        "stopped by its budget (fleet.mission.refine; FlightTolerances.replan_refine_lead_s "
        "ahead); None: no refinement")
    max_added_time_s: float = Field(
        600.0, gt=0, description="a vehicle planned this far past the old mission end gets no "
        "more searches")
    keep_brake_margin_s: float = Field(
        3.0, ge=0, description="own path kept until this long before a keep-out conflict")
    keepout_top_margin_m: float = Field(
        2.0, ge=0, description="the dropped vehicle's column reaches this far above its last "
        "known altitude (Hold altitude error)")
    search_max_expansions: int | None = Field(
        200, ge=1, description="expansions per search of the re-plan (None: the plan's "
        "search.max_expansions); around a keep-out a search needs more room than in the plan")
    coverage_without: bool = Field(
        False, description="also report the coverage without the re-plan (captures taken plus "
        "the remaining vehicles' own plans): one more commit of their captures, seconds on a "
        "large plan")
    coverage_done: bool = Field(
        False, description="also report the coverage of the captures taken alone: one more "
        "commit of them (the start state of the re-plan holds them with the kept captures)")
    leave_tries: int = Field(
        12, ge=1, description="knots of the kept path tried (latest first) for the bridge off "
        "it; the splice itself last")
    bridge_times_s: tuple[float, ...] = Field(
        (1.0, 1.6, 2.5), description="durations tried for the C2 bridge out of the kept path")
