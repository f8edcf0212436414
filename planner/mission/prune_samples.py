"""The surface samples the pruning passes read h' on (issue 13 part 2, h-photo13).

The search commits each photo by its gain on the planner's samples (``prep.samples``) and the
re-aiming pass chooses its photos on them again, so a pruning pass read on those samples meets
points the photos were chosen for: it keeps what it counts, and the held-out coverage comes
out lower (castle's ``--preset photo-economy`` plan: 92.75 % of the planner's samples at
h' >= 12 after the split pass, 91.4 % of the held-out ones; docs/benchmarks.md "Photos at
matched coverage VII"). With ``search.prune_fresh_density_per_m2`` set the passes read h' on a
set of their own instead: ``planner.scene.sampling.sample_surface`` with the plan's sampling
rules, that density and the seed ``sampling.seed + search.prune_fresh_seed_offset``. It is
never the yardstick's held-out set (planner.yardstick.holdout): a seed equal to the held-out
seed is refused, so the two sets are independent draws whatever the densities; the held-out
samples stay a yardstick the planner has not seen.

The passes count the views the planner's visibility counts (``recon.count_max_incidence_deg``,
``recon.count_max_distance_m``) unless ``search.prune_count_max_incidence_deg`` gives an
incidence of their own (``prune_count_deg``; the range stays the planner's): then their
samples, the planner's or their own, get a visibility with that limit (``own_count_samples``);
e.g. photos chosen under a 60-deg count pruned by the camera's 85 deg, the yardstick's count
(docs/benchmarks.md "Photos at matched coverage IX").

Array contracts: samples as planner.scene.sampling.SurfaceSamples; labels (n,) int as
planner.mission.group_floor.group_labels.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from planner.arrays import IntArray
from planner.params import PlannerParams


@dataclass(frozen=True)
class PruneSamples:
    """What a pruning pass reads h' on: the samples, their visibility (the planner's camera)
    and, with ``search.prune_group_floor``, their surface groups (None otherwise)."""

    samples: Any
    camera: Any
    visibility: Any
    labels: IntArray | None

    @property
    def n_samples(self) -> int:
        return int(np.asarray(self.samples.points).shape[0])


def fresh_seed(params: PlannerParams) -> int:
    """The sampling seed of the pruning's own samples; ValueError when it is the held-out
    yardstick's."""
    from planner.yardstick.holdout import HoldoutParams

    seed = params.sampling.seed + params.search.prune_fresh_seed_offset
    held_out = HoldoutParams().seed
    if seed == held_out:
        raise ValueError(f"search.prune_fresh_seed_offset: sampling.seed + it is {seed}, the "
                         "held-out yardstick's seed (planner.yardstick.holdout); choose another")
    return seed


def prune_count_deg(params: PlannerParams) -> float | None:
    """The incidence limit the pruning passes count views within:
    ``search.prune_count_max_incidence_deg``, else the planner's
    ``recon.count_max_incidence_deg`` (None: the camera's)."""
    own = params.search.prune_count_max_incidence_deg
    return params.recon.count_max_incidence_deg if own is None else own


def pruning_visibility(scene: Any, samples: Any, camera: Any, params: PlannerParams) -> Any:
    """A visibility of ``samples`` that counts as the pruning passes count: within
    ``prune_count_deg`` and the planner's range (``recon.count_max_distance_m``)."""
    from planner.recon.visibility import Visibility

    return Visibility(scene.mesh, samples, camera, workers=params.search.workers,
                      max_incidence_deg=prune_count_deg(params),
                      max_distance_m=params.recon.count_max_distance_m)


def own_count_samples(scene: Any, params: PlannerParams, on: PruneSamples) -> PruneSamples:
    """``on`` (the planner's samples and visibility) with a visibility of their own counting
    ``prune_count_deg``; ``on`` itself when that is the limit its visibility counts already."""
    from planner.recon.visibility import counted_cos_min

    if counted_cos_min(on.camera, prune_count_deg(params)) == on.visibility.cos_min:
        return on
    vis = pruning_visibility(scene, on.samples, on.camera, params)
    return PruneSamples(on.samples, on.camera, vis, on.labels)


def fresh_prune_samples(scene: Any, params: PlannerParams, camera: Any) -> PruneSamples:
    """The pruning's own samples of ``scene`` (see the module docstring); ValueError when
    ``search.prune_fresh_density_per_m2`` is None or the seed is the held-out one."""
    from planner.scene.sampling import sample_surface

    sp = params.search
    if sp.prune_fresh_density_per_m2 is None:
        raise ValueError("fresh_prune_samples: search.prune_fresh_density_per_m2 is None")
    sampling = params.sampling.model_copy(update={
        "density_per_m2": sp.prune_fresh_density_per_m2, "count": None,
        "seed": fresh_seed(params)})
    samples = sample_surface(scene, sampling)
    labels = None
    if sp.prune_group_floor is not None:
        from planner.mission.group_floor import group_labels

        labels = group_labels(scene, samples, params.recon)
    # the same counted incidence as the planner's visibility (ReconParams.
    # count_max_incidence_deg, planner.mission.prep.build_recon) unless the pruning has its own
    return PruneSamples(samples, camera, pruning_visibility(scene, samples, camera, params),
                        labels)


__all__ = ["PruneSamples", "fresh_prune_samples", "fresh_seed", "own_count_samples",
           "prune_count_deg", "pruning_visibility"]
