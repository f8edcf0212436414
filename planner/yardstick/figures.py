"""The figures every method is compared on, from the plan file alone (issue 13, "the
yardstick"; ``reconfleet evaluate``, bench/bench_plan.py).

``yardstick_figures(plan, scene)`` adds to the evaluate metrics (planner.yardstick.evaluate):

- held-out coverage at h' >= 8, 12, 16 and mean h' (planner.yardstick.holdout: other samples, 1 per
m^2,
  the same surface and heuristic constants for every method);
- photos, total length, max and mean mission time per vehicle (``mean_time_s``);
- J / J_ref of every vehicle's geometric path re-timed by one rule (planner.traj.retime:
  ``energy_retimed``, ``max_time_retimed_s``); J at an equal maximum mission time is computed
  across methods by the bench (``planner.traj.retime.energy_at_time``);
- physical energy in Wh of the trajectories as planned, total and per vehicle, and each
  vehicle's fraction of the usable battery (planner.energy), plus the same for the re-timed
  trajectories (``energy_wh_retimed``).
"""

from __future__ import annotations

from typing import Any

import numpy as np

YARDSTICK_KEYS = ("coverage_h8", "coverage_h12", "coverage_h16", "mean_h_holdout",
                  "n_holdout_samples", "mean_time_s", "energy_retimed", "max_time_retimed_s",
                  "energy_wh", "max_battery_fraction", "energy_wh_retimed")


def yardstick_figures(plan: Any, scene: Any) -> dict[str, Any]:
    """The yardstick figures of a plan on its scene (see the module docstring)."""
    from planner.energy import EnergyParams, plan_energy, trajectory_energy_wh
    from planner.traj.retime import retimed_figures
    from planner.yardstick.holdout import plan_holdout

    ep = EnergyParams()
    out: dict[str, Any] = dict(plan_holdout(plan, scene))
    durations = [float(v.trajectory.duration_s - v.trajectory.start_s) for v in plan.vehicles]
    out["mean_time_s"] = float(np.mean(durations))
    out["time_per_vehicle_s"] = durations
    out["photos_per_vehicle"] = [len(v.captures) for v in plan.vehicles]
    out.update(plan_energy(plan, ep))
    rt = retimed_figures(plan)
    trs = rt.pop("trajectories")
    out.update(rt)
    out["energy_wh_retimed"] = float(sum(trajectory_energy_wh(t, ep) for t in trs))
    return out
