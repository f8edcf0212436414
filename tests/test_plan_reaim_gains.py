"""The re-aiming pass's fast parts (issue 13, part 2): planner.mission.reaim_gains and
planner.mission.lazy_greedy, each against its reference twin.

- ``fov_masks`` gives, for every pitch of a group, the points ``Camera.in_fov`` gives;
- ``GroupGains`` (the gains of a position's pitches, kept between evaluations and brought up
  to date incrementally) equals ``ReconState.marginal_gain`` for every pitch, on a state that
  grows by random views between the evaluations, with a storage cap small enough to fill;
- ``lazy_greedy`` picks what ``plain_greedy`` picks, pick for pick, on random submodular
  instances (capped weighted coverage, integer weights so that ties occur) with a blocking
  rule and a stop, by hypothesis.
"""

from __future__ import annotations

from typing import Any

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scene_helpers import box_scene

import planner.mission.prep as mission_prep
from planner.mission import GroupGains, fov_masks, group_bases, pitch_grid_rad, plain_greedy
from planner.mission.lazy_greedy import lazy_greedy
from planner.params import PlannerParams
from planner.recon import ReconState


@pytest.fixture(scope="module")
def prep() -> Any:
    scene = box_scene(22.0, (((0.0, 0.0), (10.0, 10.0, 12.0)),))
    return mission_prep.prepare(scene, PlannerParams())


def _views(n: int, seed: int) -> list[tuple[np.ndarray, float, float]]:
    """n random views around the box (position (3,), yaw, pitch)."""
    rng = np.random.default_rng(seed)
    out = []
    for _ in range(n):
        a = rng.uniform(0, 2 * np.pi)
        r = rng.uniform(14.0, 24.0)
        pos = np.array([r * np.sin(a), r * np.cos(a), rng.uniform(4.0, 22.0)])
        yaw = float((a + np.pi + rng.normal(0, 0.3)) % (2 * np.pi))
        out.append((pos, yaw, float(np.radians(rng.uniform(-60.0, 0.0)))))
    return out


def test_fov_masks_are_the_cameras(prep: Any) -> None:
    pitches = pitch_grid_rad(prep.params.camera, 10.0)
    views = _views(6, 1)
    fwd, right, up = group_bases(np.array([v[1] for v in views]), pitches)
    for g, (pos, yaw, _) in enumerate(views):
        vs = prep.visibility.view_set(pos)
        masks = fov_masks(prep.camera, vs, (fwd[g], right[g], up[g]))
        pts = vs.offsets.astype(np.float64) + vs.pos_enu
        for p, mask in zip(pitches, masks, strict=True):
            assert np.array_equal(mask, prep.camera.in_fov(pos, yaw, float(p), pts))


def test_group_gains_equal_marginal_gain_as_the_state_grows(prep: Any) -> None:
    recon = prep.params.recon.model_copy(update={"max_obs_per_point": 6})
    state = ReconState(prep.samples, prep.camera, prep.visibility, recon)
    pitches = pitch_grid_rad(prep.params.camera, 15.0)
    cap_h = 14.0
    probes = _views(5, 2)
    fwd, right, up = group_bases(np.array([v[1] for v in probes]), pitches)
    groups = [GroupGains(prep.visibility.view_set(pos),
                         fov_masks(prep.camera, prep.visibility.view_set(pos),
                                   (fwd[g], right[g], up[g])), cap_h)
              for g, (pos, _, _) in enumerate(probes)]
    checked = 0
    for step, view in enumerate(_views(40, 3)):
        state.commit(*view)
        if step % 3:  # evaluated every third commit: several slots stored in between
            continue
        for gg, (pos, yaw, _) in zip(groups, probes, strict=True):
            fast = gg.gains(state)
            ref = [state.marginal_gain(pos, yaw, float(p), cap_h) for p in pitches]
            assert np.allclose(fast, ref, rtol=1e-5, atol=1e-6)
            checked += int(np.count_nonzero(ref))
    assert checked > 50  # the probes saw gains to compare, not only zeros
    assert np.max(state._m) == recon.max_obs_per_point  # the storage cap was reached


@settings(max_examples=60, deadline=None)
@given(st.data())
def test_lazy_greedy_picks_what_the_plain_greedy_picks(data: st.DataObject) -> None:
    n_elem = data.draw(st.integers(1, 12))
    n_cand = data.draw(st.integers(1, 14))
    weights = [data.draw(st.lists(st.integers(0, 4), min_size=n_elem, max_size=n_elem))
               for _ in range(n_cand)]
    caps = data.draw(st.lists(st.integers(1, 6), min_size=n_elem, max_size=n_elem))
    times = data.draw(st.lists(st.integers(0, 9), min_size=n_cand, max_size=n_cand))
    stop_at = data.draw(st.integers(1, 40))
    gap = data.draw(st.integers(0, 3))

    def run(kind: str) -> list[int]:
        level = np.zeros(n_elem, dtype=np.int64)
        taken: list[int] = []

        def gain(k: int) -> float:
            w = np.asarray(weights[k])
            return float((np.minimum(level + w, caps) - np.minimum(level, caps)).sum())

        def take(k: int) -> bool:
            level[:] += np.asarray(weights[k])
            taken.append(k)
            return int(np.minimum(level, caps).sum()) >= stop_at

        def blocked(k: int) -> bool:
            return any(abs(times[k] - times[j]) < gap or j == k for j in taken)

        if kind == "lazy":
            return lazy_greedy([gain(k) for k in range(n_cand)], gain, take, blocked, 0.0)
        return plain_greedy(n_cand, gain, take, blocked, 0.0)

    assert run("lazy") == run("plain")
