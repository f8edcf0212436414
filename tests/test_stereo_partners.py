"""Stereo match partners for the photo passes (planner.mission.stereo_partners; issue 15,
h-e95; ``SearchParams.prune_stereo_partners``, off by default).

- the median depth per photo is its observations' median distance;
- two parallel photos at a baseline / depth inside the dense stage's range are stereo
  partners; turned by more than the axis limit, or too far apart, or too close, they are not;
- with the setting off the partner matrix is the overlap partners unchanged, with it on the
  unlike pairs are cut (each assertion fails with it off);
- the pruning pass with it on keeps every remaining photo its stereo partners, recomputed
  here from the photos (min(prune_min_partners, those before)), which the pass with it off
  does not promise.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
from recon_helpers import random_photos
from scene_helpers import box_scene
from scipy import sparse

import planner.mission.prep as mission_prep
from planner.io import Capture
from planner.mission import median_depth_m, restrict_to_stereo, stereo_compatible
from planner.mission.prune_captures import prune_captures
from planner.params import PlannerParams, SearchParams

ON = SearchParams(prune_stereo_partners=True)


def _cap(x: float, yaw_deg: float = 0.0, pitch_deg: float = -45.0) -> Capture:
    return Capture(0.0, np.array([x, 0.0, 20.0]), math.radians(yaw_deg), math.radians(pitch_deg))


def test_median_depth_is_the_median_distance_of_each_photo() -> None:
    view = np.array([1, 0, 1, 1, 0, 3])
    dist = np.array([5.0, 2.0, 1.0, 9.0, 4.0, 7.0])
    out = median_depth_m(view, dist, 4)
    assert out[0] == 3.0 and out[1] == 5.0 and out[3] == 7.0 and np.isnan(out[2])


def test_parallel_pairs_within_the_ratio_are_partners_and_others_are_not() -> None:
    caps = [_cap(0.0), _cap(4.0), _cap(4.0, yaw_deg=20.0), _cap(20.0), _cap(0.5),
            _cap(4.0, pitch_deg=-70.0)]
    depth = np.full(len(caps), 30.0)  # ratios 4/30 = 0.13, 20/30 = 0.67, 0.5/30 = 0.017
    rows = np.zeros(5, dtype=np.int64)
    cols = np.arange(1, 6)
    ok = stereo_compatible(caps, depth, rows, cols, ON)
    assert ok.tolist() == [True, False, False, False, False]
    wide = ON.model_copy(update={"prune_stereo_max_axis_deg": 30.0})
    assert stereo_compatible(caps, depth, rows, cols, wide).tolist() == [
        True, True, False, False, True]


def test_the_setting_off_keeps_the_overlap_partners_and_on_cuts_the_unlike_ones() -> None:
    caps = [_cap(0.0), _cap(4.0), _cap(4.0, yaw_deg=20.0)]
    part = sparse.csr_matrix(np.array([[0, 1, 1], [1, 0, 1], [1, 1, 0]], dtype=bool))
    view = np.array([0, 1, 2])
    dist = np.array([30.0, 30.0, 30.0])
    off = restrict_to_stereo(part, caps, view, dist, SearchParams())
    assert (off != part).nnz == 0
    on = restrict_to_stereo(part, caps, view, dist, ON).toarray()
    assert on.tolist() == [[False, True, False], [True, False, False], [False, False, False]]


def _stereo_counts(prep: Any, caps: list[Capture], sp: SearchParams) -> np.ndarray:
    """(n,) stereo partners of each photo among ``caps``, brute force: photos sharing
    ``prune_min_overlap`` of each one's visible samples, cut by stereo_compatible on each
    photo's median distance to the samples it sees."""
    seen, depth = [], np.full(len(caps), np.nan)
    for k, c in enumerate(caps):
        vis = prep.visibility.visible(c.pos_enu, c.yaw_rad, c.gimbal_pitch_rad)
        seen.append(set(vis.tolist()))
        if vis.size:
            depth[k] = float(np.median(np.linalg.norm(
                prep.samples.points[vis] - np.asarray(c.pos_enu), axis=1)))
    out = np.zeros(len(caps), dtype=np.int64)
    for a, sa in enumerate(seen):
        for b, sb in enumerate(seen):
            sh = len(sa & sb)
            if a == b or not sa or not sb or sh < sp.prune_min_overlap * max(len(sa), len(sb)):
                continue
            r, c = np.array([a, b]), np.array([b, a])
            out[a] += int(stereo_compatible(caps, depth, r, c, sp).any())
    return out


def test_the_pruning_keeps_every_photo_its_stereo_partners() -> None:
    prep = mission_prep.prepare(box_scene(22.0, (((0.0, 0.0), (10.0, 10.0, 12.0)),)),
                                PlannerParams())
    photos = random_photos(prep, 7, 30)
    # twins: each photo with a parallel copy 3 m east, so stereo partners exist
    twins = [[c, Capture(c.t_s + 0.5, np.asarray(c.pos_enu) + np.array([3.0, 0.0, 0.0]),
                         c.yaw_rad, c.gimbal_pitch_rad)] for v in photos for c in v]
    photos = [[c for pair in twins[i::2] for c in pair] for i in range(2)]
    flat = [c for v in photos for c in v]
    sp = prep.params.search.model_copy(update={"prune_stereo_partners": True,
                                               "prune_slack_h": 1.0})
    before = _stereo_counts(prep, flat, sp)
    assert before.max() >= 1
    out, rep = prune_captures(photos, prep.camera, prep.visibility, prep.params.recon, sp)
    kept = [c for v in out for c in v]
    assert rep.n_after < rep.n_before
    idx = [i for i, c in enumerate(flat) if id(c) in {id(k) for k in kept}]
    after = _stereo_counts(prep, kept, sp)
    assert np.all(after >= np.minimum(before[idx], sp.prune_min_partners))
