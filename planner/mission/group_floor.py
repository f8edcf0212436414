"""Per surface group floors of the photo passes (``SearchParams.prune_group_floor``; issue 15,
h-wall15): the re-aiming (planner.mission.reaim_captures) and the pruning
(planner.mission.prune_captures) keep the plan's share of the planner's samples at h' >= good_h,
but not where it is: on town the photo-economy preset's passes left building 12's east wall at
83.6 % of its samples while every other face kept 90-100 % (docs/benchmarks.md, h-town15). A
floor keeps each group's count of samples at h' >= good_h at min(its count before the pass,
ceil(floor x its size)).

The groups are planner.recon.surface_groups' (one building x one orientation), those of at
least ``recon.group_min_samples`` samples (``group_labels``); the others and the ground carry
-1 and are not held.

Array contracts: labels (n,) int, one per planner sample; p (k,) sample indices; h' arrays (k,).
"""

from __future__ import annotations

from typing import Any

import numpy as np

from planner.arrays import BoolArray, FloatArray, IntArray
from planner.params import ReconParams

_EPS = 1e-9  # float slack of floor x size


class GroupFloor:
    """The per-group floors of a pass (module docstring, "Group floors"): labels (n,) int
    (-1: no group), count (G,) samples of each group at h' >= good_h now, least (G,) the
    floor of each count."""

    def __init__(self, labels: IntArray, covered: BoolArray, floor: float) -> None:
        lab = np.asarray(labels, dtype=np.int64)
        if lab.shape != covered.shape:
            raise ValueError(f"group labels {lab.shape} do not match the samples "
                             f"{covered.shape}")
        self.labels = lab
        n_g = int(lab.max()) + 1 if lab.size else 0
        inside = lab >= 0
        size = np.bincount(lab[inside], minlength=n_g)
        self.count = np.bincount(lab[inside & covered], minlength=n_g).astype(np.int64)
        self.least = np.minimum(self.count, np.ceil(floor * size - _EPS).astype(np.int64))

    def _lost(self, p: IntArray, hp_before: FloatArray, hp_after: FloatArray,
              good_h: float) -> IntArray:
        lab = self.labels[p]
        gone = (hp_before >= good_h) & (hp_after < good_h) & (lab >= 0)
        return np.bincount(lab[gone], minlength=self.count.size).astype(np.int64)

    def allows(self, p: IntArray, hp_before: FloatArray, hp_after: FloatArray,
               good_h: float) -> bool:
        """Whether points p going from h' hp_before to hp_after keep every group's floor."""
        return bool(np.all(self.count - self._lost(p, hp_before, hp_after, good_h)
                           >= self.least))

    def reached(self, covered: BoolArray) -> bool:
        """Whether every group of a selection whose samples at h' >= good_h are ``covered``
        (n,) bool is at its floor (the re-aiming's stop)."""
        inside = self.labels >= 0
        n = np.bincount(self.labels[inside & covered], minlength=self.count.size)
        return bool(np.all(n >= self.least))

    def remove(self, p: IntArray, hp_before: FloatArray, hp_after: FloatArray,
               good_h: float) -> None:
        self.count -= self._lost(p, hp_before, hp_after, good_h)


def group_floor(groups: IntArray | None, covered: BoolArray,
                floor: float | None) -> GroupFloor | None:
    """The pass's GroupFloor (None when ``floor`` or ``groups`` is None)."""
    if floor is None or groups is None:
        return None
    return GroupFloor(groups, covered, floor)


def group_labels(scene: Any, samples: Any, recon: ReconParams) -> IntArray:
    """(n,) int: each planner sample's surface group (planner.recon.surface_groups), -1 for
    the ground and for groups of fewer than ``recon.group_min_samples`` samples."""
    from planner.recon.surface_groups import surface_groups

    sg = surface_groups(scene, samples, recon)
    small = np.flatnonzero(sg.size < recon.group_min_samples)
    lab = np.array(sg.label, dtype=np.int64)
    lab[np.isin(lab, small)] = -1
    return lab


__all__ = ["GroupFloor", "group_floor", "group_labels"]
