"""Per surface group floors of the photo passes (``search.prune_group_floor``,
planner.mission.group_floor; issue 15, h-wall15) and the re-aiming at the search's pitches only
(``search.reaim_pitch_set_only``).

- GroupFloor's counts and floors on a known labelling: min(count before, ceil(floor x size)),
  a removal refused exactly when it takes a group under it, the ground (-1) never held;
- the coverage pruning asked for a low share strips some face of the box below the floor
  without it, and with it every group keeps min(its count before, ceil(floor x size)) samples
  at h' >= good_h, recomputed from scratch pair by pair (the split pass too);
- the re-aiming with the floor ends with every group at min(the planned photos' count, floor
  x size); with ``reaim_pitch_set_only`` every photo is at one of ``pitch_set_deg``.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
import pytest
from recon_helpers import h_prime_from_scratch, prepared_box, random_photos
from scene_helpers import box_scene

from planner.mission import GroupFloor, group_labels, plan_mission
from planner.mission.prune_captures import prune_captures
from planner.mission.reaim_captures import reaim_captures
from planner.params import PlannerParams

FLOOR = 0.9
LAUNCH = np.array([[-15.0, -18.0, 0.0], [15.0, -18.0, 0.0]])


def _scene() -> Any:
    return box_scene(22.0, (((0.0, 0.0), (10.0, 10.0, 12.0)),))


def _counts(labels: np.ndarray, covered: np.ndarray) -> np.ndarray:
    inside = labels >= 0
    return np.bincount(labels[inside & covered], minlength=int(labels.max()) + 1)


def _least(labels: np.ndarray, covered: np.ndarray, floor: float) -> np.ndarray:
    size = np.bincount(labels[labels >= 0], minlength=int(labels.max()) + 1)
    return np.minimum(_counts(labels, covered), np.ceil(floor * size - 1e-9).astype(int))


def test_the_floor_of_each_group_is_the_lesser_of_its_count_and_its_share() -> None:
    labels = np.array([0, 0, 0, 0, 1, 1, 1, 1, -1, -1])
    covered = np.array([1, 1, 1, 1, 1, 1, 0, 0, 1, 1], dtype=bool)
    gf = GroupFloor(labels, covered, 0.5)
    assert gf.count.tolist() == [4, 2] and gf.least.tolist() == [2, 2]
    hb = np.full(3, 20.0)
    uncovered = np.full(3, 1.0)
    assert gf.allows(np.array([0, 1]), hb[:2], uncovered[:2], 12.0)  # group 0: 4 -> 2
    assert not gf.allows(np.array([0, 1, 2]), hb, uncovered, 12.0)  # 4 -> 1 < 2
    assert not gf.allows(np.array([4]), hb[:1], uncovered[:1], 12.0)  # group 1 at its floor
    assert gf.allows(np.array([4]), hb[:1], np.full(1, 13.0), 12.0)  # still covered
    assert gf.allows(np.array([8, 9]), hb[:2], uncovered[:2], 12.0)  # the ground: not held
    gf.remove(np.array([0, 1]), hb[:2], uncovered[:2], 12.0)
    assert gf.count.tolist() == [2, 2]
    assert not gf.allows(np.array([2]), hb[:1], uncovered[:1], 12.0)
    assert gf.reached(covered) and not gf.reached(np.zeros(10, dtype=bool))
    with pytest.raises(ValueError, match="do not match"):
        GroupFloor(labels, covered[:5], 0.5)


def test_group_labels_name_the_box_faces_and_leave_the_ground_out() -> None:
    prep = prepared_box()
    lab = group_labels(prep.scene, prep.samples, prep.params.recon)
    ground = np.asarray(prep.samples.is_ground, dtype=bool)
    assert np.all(lab[ground] == -1)
    sizes = np.bincount(lab[lab >= 0])
    assert len(sizes) == 5  # a roof and four walls
    assert np.all(sizes[sizes > 0] >= prep.params.recon.group_min_samples)


@pytest.mark.parametrize("objective", ["coverage", "coverage_split"])
def test_the_coverage_pruning_keeps_every_group_at_its_floor(objective: str) -> None:
    prep = prepared_box()
    rp = prep.params.recon
    lab = group_labels(prep.scene, prep.samples, rp)
    photos = random_photos(prep, 3, 60)
    flat = [c for v in photos for c in v]
    before = h_prime_from_scratch(prep, flat) >= rp.good_h
    least = _least(lab, before, FLOOR)
    free = prep.params.search.model_copy(update={"prune_objective": objective})
    held = free.model_copy(update={"prune_group_floor": FLOOR})
    out_free, _ = prune_captures(photos, prep.camera, prep.visibility, rp, free, 0.3)
    out_held, rep = prune_captures(photos, prep.camera, prep.visibility, rp, held, 0.3, lab)
    kept_free = [c for v in out_free for c in v]
    kept_held = [c for v in out_held for c in v]
    after_free = _counts(lab, h_prime_from_scratch(prep, kept_free) >= rp.good_h)
    after_held = _counts(lab, h_prime_from_scratch(prep, kept_held) >= rp.good_h)
    assert np.any(after_free < least)  # the case the floor is for
    assert np.all(after_held >= least)
    assert rep.n_after == len(kept_held) < len(flat)  # it still prunes
    assert len(kept_held) > len(kept_free)


def _planned_box() -> tuple[Any, PlannerParams]:
    p = PlannerParams()
    p = p.model_copy(update={
        "allocation": p.allocation.model_copy(update={"iterations": 30}),
        "search": p.search.model_copy(update={"prune_captures": False, "reaim_dt_s": 2.0})})
    return plan_mission(_scene(), p, 2, LAUNCH, 4), p


def test_the_reaiming_reaches_every_group_floor_and_can_keep_to_the_search_pitches() -> None:
    import planner.mission.prep as mission_prep

    planned, p = _planned_box()
    prep = mission_prep.prepare(_scene(), p)
    rp = p.recon
    lab = group_labels(prep.scene, prep.samples, rp)
    trs = [v.trajectory for v in planned.vehicles]
    photos = [list(v.captures) for v in planned.vehicles]
    flat_in = [c for v in photos for c in v]
    least = _least(lab, h_prime_from_scratch(prep, flat_in) >= rp.good_h, 1.0)
    sp = p.search.model_copy(update={"prune_group_floor": 1.0, "reaim_pitch_set_only": True})
    out, _ = reaim_captures(trs, photos, prep.samples, prep.camera, prep.visibility, rp, sp,
                            lab)
    flat = [c for v in out for c in v]
    after = _counts(lab, h_prime_from_scratch(prep, flat) >= rp.good_h)
    assert np.all(after >= least)
    allowed = [math.radians(d) for d in p.camera.pitch_set_deg]
    assert all(min(abs(c.gimbal_pitch_rad - a) for a in allowed) < 1e-9 for c in flat)
