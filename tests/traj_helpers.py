"""Shared helpers for the planner-traj tests: random waypoints and trajectories."""

from __future__ import annotations

import numpy as np
from hypothesis import strategies as st

from planner.traj import PiecewiseQuintic, min_jerk_through


def random_waypoints(rng: np.random.Generator, n: int, step_m: float = 8.0) -> np.ndarray:
    """(n, 3) random-walk waypoints above z = 10 m (vertical steps smaller)."""
    steps = rng.normal(0.0, step_m, (n, 3)) * np.array([1.0, 1.0, 0.25])
    return np.cumsum(steps, axis=0) + np.array([0.0, 0.0, 20.0])


def random_traj(seed: int, n: int = 8, yaw: bool = True) -> PiecewiseQuintic:
    rng = np.random.default_rng(seed)
    wp = random_waypoints(rng, n)
    return min_jerk_through(wp, yaw_rad=rng.uniform(-np.pi, np.pi, n) if yaw else None)


coord = st.floats(-40.0, 40.0, allow_nan=False, allow_infinity=False)
waypoint = st.tuples(coord, coord, st.floats(5.0, 30.0))
waypoint_lists = st.lists(waypoint, min_size=2, max_size=7)
yaw_value = st.floats(-np.pi, np.pi, allow_nan=False)
