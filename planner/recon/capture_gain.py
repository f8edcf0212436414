"""Which photos are worth taking: the submodular-gain rule of the captures (issue 13, part 2).

The paper chooses its viewpoints by the submodular heuristic h' (eq. 6): a view's value is what
it adds to h', and h' saturates at h_max, so a view over points that are already well covered
adds almost nothing. The planner's captures (the search's viewpoints and the photos between
them, planner.traj.refit.mid_captures) are each taken only when their *marginal gain* is worth a
photo: ``ReconState.marginal_gain``, the rise of sum over the view's points of
min(h', ``capture_gain_cap_h``) plus k7 per point no view has seen yet, must reach
``capture_min_gain`` * c_ref (c_ref: the median best c of a fresh candidate, about k7 times the
points a typical view sees, planner.mission.prep). Measured on castle before the rule
(cap 14): a third of the 1943 photos gained < 0.1 c_ref, 44 % < 0.25 c_ref.

The cap sits above the coverage threshold good_h (12) so that the held-out samples between the
planner's samples, which the same views see from slightly other angles, are covered too.
``capture_gain_cap_h`` None turns the rule off (every capture the search or the mid-segment rule
offers is taken, the behaviour before issue 13's part 2).

The GSD limit (``capture_gain_gsd_factor``, off by default; issues 13 and 15): the gain counts
only the points a photo resolves at the target GSD, ``d / cos(incidence) <= factor * d_max``
(``ReconState.set_gain_gsd_limit``, set by planner.mission.prep). d_max is the distance at
which a surface facing the camera is imaged at the target GSD (planner.recon.camera); seen at
incidence theta, its footprint per pixel is 1 / cos theta larger, so a roof seen at 70 deg from
40 m is imaged at 2.9x the target GSD. The paper's visibility keeps such points (d <= d_max,
incidence < 85 deg) and its h weighs them down (cos theta, 1 - d / d_max), but a view over
many of them still gained much by their number: measured on demo (bench/bench_photo_range.py),
56 % of ours' photos were taken at the -20 deg gimbal pitch and 45 % of what they saw was at
60-85 deg incidence (TSP: 12 of its 186 photos at -20 deg, 26 %). The limit applies to the
decision and to the search's score (``search_by_gain``), not to h: what a committed photo adds to
the reconstructability is still the paper's eq. 5 over everything it sees. Measured
(docs/benchmarks.md): at factor 1.5 castle needs 1.12x TSP's photos at TSP's coverage instead
of 1.18x, but flies 9 % longer, and demo building 1 reconstructs less completely (C @ 30 cm
75.1 -> 57.8 %, Error 95 33.8 -> 34.6 cm); at 1.0 Error 95 falls to 26.4 cm, completeness to
49.4 %, and castle flies 28 % longer. So it stays off by default.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from planner.arrays import FloatArray


def gain_rule_on(prep: Any) -> bool:
    """True when the capture-gain rule is active (``SearchParams.capture_gain_cap_h`` set)."""
    return prep.params.search.capture_gain_cap_h is not None


def capture_gain(prep: Any, pos: FloatArray, yaw_rad: float, pitch_rad: float) -> float:
    """Marginal gain of a photo at pos (3,) ENU, heading yaw_rad, gimbal pitch_rad, in units
    of c_ref (see the module docstring); nothing is committed."""
    cap = prep.params.search.capture_gain_cap_h
    g = prep.recon.marginal_gain(np.asarray(pos, dtype=np.float64), yaw_rad, pitch_rad,
                                 float(cap))
    return float(g) / (prep.c_ref if prep.c_ref > 0 else 1.0)


def worth_capturing(prep: Any, pos: FloatArray, yaw_rad: float, pitch_rad: float) -> bool:
    """True when the rule is off or the photo's gain reaches ``capture_min_gain`` c_ref."""
    if not gain_rule_on(prep):
        return True
    return capture_gain(prep, pos, yaw_rad, pitch_rad) >= prep.params.search.capture_min_gain


__all__ = ["capture_gain", "gain_rule_on", "worth_capturing"]
