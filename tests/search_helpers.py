"""Shared fixtures of the planner-search tests (helper C): the demo scene, reduced parameters."""

from __future__ import annotations

from functools import lru_cache
from typing import Any

import numpy as np

from planner.params import PlannerParams

#: the candidate lattice of the extra-neighbour tests (roof views, view attractors), metres
LATTICE_SPACING_M = 4.0


def lattice() -> np.ndarray:
    """(n, 3) float, metres ENU: a candidate lattice LATTICE_SPACING_M apart, x and y in
    [-20, 20], z in [8, 40]."""
    ax = np.arange(-20.0, 20.1, LATTICE_SPACING_M)
    zs = np.arange(8.0, 40.1, LATTICE_SPACING_M)
    g = np.meshgrid(ax, ax, zs, indexing="ij")
    return np.column_stack([a.ravel() for a in g])


def small_params(**search: Any) -> PlannerParams:
    """Defaults with a short search: few rounds, a short mission (fast tests)."""
    p = PlannerParams()
    upd = {"max_rounds": 3, "mission_time_budget_s": 40.0, **search}
    return p.model_copy(update={"search": p.search.model_copy(update=upd)})


@lru_cache(maxsize=2)
def demo_scene() -> Any:
    from planner.scene import build_scene

    return build_scene("demo")


@lru_cache(maxsize=2)
def demo_prep() -> Any:
    """A prepared demo scene (fresh ReconState: tests must not commit to it)."""
    from planner.mission import prepare

    return prepare(demo_scene(), PlannerParams())


@lru_cache(maxsize=1)
def demo_plan() -> Any:
    """A 3-vehicle demo plan with reduced parameters (seed 7)."""
    from planner.mission import plan_mission

    return plan_mission(demo_scene(), small_params(), 3, None, 7, None)
