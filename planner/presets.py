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
    # Measured against TSP at ours' held-out h' >= 12 (bench/bench_photo_coverage.py):
    # castle / town / school 0.96 / 1.00 (0.997) / 0.99x its photos, 0.75 / 0.80 (0.795) /
    # 0.67x its max mission time, 0.70 / 0.77 / 0.66x its Wh, at 91.4 / 91.5 / 91.5 % (TSP's
    # default 91.2 / 91.1 / 91.1 %); with the planner's samples drawn with seed 1 instead
    # 1.01 / 1.004 / 1.004x, town 0.89x the time at 91.0 %, with seed 2 1.00 / 1.01 / 0.98x,
    # castle at 91.1 %, town 0.83x the time: at the edge, not robust. Not the
    # default: planning CPU 1.8 / 2.4 / 1.9x the default's (the re-aiming pass 17 / 28 / 37 s)
    # and a higher J.
    # energy_budget 130: the faster turns double J (town 57.7-64.1 J_ref against the default
    # budget 65, which would end the planning short); no measured plan reached 65 (each
    # stopped on its coverage target), so the figures above hold with it.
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
