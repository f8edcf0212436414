"""Named presets: sets of departures from planner.params' defaults (``reconfleet plan --preset``).
"""

from __future__ import annotations

from planner.params import PlannerParams

# The paper's values (Sui et al. 2023, section 4.2.3) where our defaults differ, and our
# additions the paper does not have turned off: d_ext 7 / 10 m (r_neib 5 / 7, d_end 30, b1-b3,
# k4-k7, h_max, k3, r0, N_t 7 / 12, the 92 % / 65 termination are already the paper's), the
# neighbour ball around v_ext on the 3D end tangent with Euclidean distances, captures at the
# viewpoints only, no re-timing for J + rho T, no balancing between vehicles, eq. 15's c in the
# search and a photo at every viewpoint (no capture-gain rule, planner.recon.capture_gain, no
# pruning, planner.mission.prune_captures).
PRESETS: dict[str, dict[str, dict[str, object]]] = {
    "default": {},
    "paper": {"search": {"d_ext_small_m": 7.0, "d_ext_large_m": 10.0, "level_tangent": False,
                         "neighbour_z_scale": 1.0, "mid_captures": False,
                         "time_price_jref_per_s": 0.0, "balance_slack_s": None,
                         "work_stealing": False, "capture_gain_cap_h": None,
                         "search_by_gain": False, "prune_captures": False,
                         "capture_gain_gsd_factor": None}},
    # Coarser planning samples (0.18 instead of 0.35 per m^2; the held-out yardstick keeps its
    # own 1 per m^2, planner.yardstick.holdout), measured in docs/benchmarks.md ("Planning time",
    # branch h-speed4): planning CPU 0.93x (castle), 0.76x (town), 0.74x (school) of the
    # default's at the same load; fewer photos, mission time and Wh on castle and school at
    # held-out h' >= 12 within 0.1 point, but on town more photos (1194 vs 1166) and held-out
    # h' >= 12 only at TSP's level (90.8 %), so it is not the default.
    "coarse-samples": {"sampling": {"density_per_m2": 0.18}},
    # Fewer photos at the same coverage (issue 13 part 2; docs/benchmarks.md, "Photos at matched
    # coverage III", h-view13): the mission flies on to 95 % of the planner's samples, its
    # photos are chosen again along the flown paths (re-aiming, kept only when it ends with no
    # more photos than the search's) and pruned back to 92 % by the split pass (stopped on a
    # half of the samples it did not choose on); a second of flight is priced 0.1 J_ref in the
    # re-timing instead of 0.02 (faster, jerkier turns: the longer flight's time comes back).
    # Measured against TSP at ours' held-out h' >= 12 (bench/bench_photo_coverage.py;
    # docs/benchmarks.md "Photos at matched coverage V", h-econ13, on main da3f2f8): castle /
    # town / school 0.96 / 0.997 / 0.98x its photos, 0.75 / 0.80 (0.798) / 0.70x its max
    # mission time, 0.71 / 0.77 / 0.69x its Wh, at 91.4 / 91.5 / 91.4 % (TSP's default 91.2 /
    # 91.1 / 91.1 %); with the planner's samples drawn with seed 1 instead 1.014 / 1.013 /
    # 0.999x, town 0.82x the time; seed 2 0.99 / 1.025 / 0.98x, castle at 90.95 %, town 0.82x
    # the time; seed 3 0.98 / 0.994 / 0.99x, town 0.85x the time at 91.02 %: met at seed 0
    # only, at the edge, not robust. h-econ13's levers (recon.overshoot_time_fraction,
    # search.reaim_stop_fraction, search.prune_swap_pass) did not close the gap and are not in
    # it. Not the default: planning CPU about 2x the default's (1.8 / 2.4 / 1.9x side by side
    # in III; the re-aiming pass 7-27 s) and a higher J.
    # energy_budget 130: the faster turns double J (town 57.7-66.6 J_ref over seeds 0-3
    # against the default budget 65, which would end the planning short: seed 2 reached 66.6,
    # h-econ13); each measured plan stopped on its coverage target, not on the budget.
    "photo-economy": {"recon": {"target_fraction": 0.95},
                      "search": {"prune_split_pass": True, "prune_split_target": 0.92,
                                 "reaim_captures": True, "time_price_jref_per_s": 0.1,
                                 "energy_budget": 130.0}},
}


def with_preset(params: PlannerParams, name: str) -> PlannerParams:
    """``params`` with the preset ``name`` (``PRESETS``) applied; ValueError for an unknown one."""
    if name not in PRESETS:
        raise ValueError(f"unknown preset {name!r} (known: {', '.join(PRESETS)})")
    upd = PRESETS[name]
    return params.model_copy(update={k: getattr(params, k).model_copy(update=v)
                                     for k, v in upd.items()})


__all__ = ["PRESETS", "with_preset"]
