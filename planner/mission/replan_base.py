"""What a re-plan starts from, made once per flown plan (issue 14, part 2): ``ReplanBase``.

A re-plan needs the ReconState of the captures already taken plus the captures the remaining
vehicles keep on their own paths (``planner.mission.replan``): on school that is 1000 to 2000
commits, each a visibility look-up and the pair terms of eq. 1-5. ``ReplanBase.build`` does that
work where the flown plan's scene is prepared (the daemon's planning worker at flight start,
``fleet.mission.replanner.LocalReplanner``), before any vehicle drops out:

- the direction-independent visibility of every candidate viewpoint and every planned capture
  position is precomputed (``Visibility.precompute``): the re-plan's searches and commits look
  it up instead of ray casting;
- the full plan's coverage (``full_coverage``);
- per vehicle v, its *chain*: a ReconState holding every planned capture, committed in the
  order [the other vehicles' captures, by time] then [v's own, by time].

The views a re-plan starts from when v drops are (nearly) the chain of v without a suffix of v's
own captures (those after its drop), so ``start_state`` copies the chain, rolls it back to its
longest prefix made of views that are wanted, then commits the wanted views not yet in it.

The order of the commits is part of the state (``ReconState`` stores at most
``max_obs_per_point`` observations per point, the first ones), so both ``start_state`` and its
reference ``reference_start_state`` (commit the wanted views one by one on the pristine state)
commit in one *canonical order*: the chain's order for the views in it, then the others as given.
The tests compare the two (same h, same observations).

Memory: one ReconState per vehicle plus its view records (about 170 MB per vehicle on school),
and the visibility table (about 70 MB on school).
"""

from __future__ import annotations

import logging
import time
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from planner.io.planfile import Plan

log = logging.getLogger(__name__)

#: a view as the re-plan commits it: (vehicle id, capture with t_s, pos_enu, yaw_rad,
#: gimbal_pitch_rad)
View = tuple[str, Any]
ViewKey = tuple[str, int, int, int, int, int, int]
_MM = 1000.0  # key resolution: millimetres, milliseconds
_URAD = 1e6  # key resolution of angles: microradians


def full_coverage(plan: Plan, prep: Any) -> float:
    """The full plan's coverage (every capture of every vehicle; ``prep`` left as it was)."""
    recon = prep.recon.copy()
    for v in plan.vehicles:
        for c in v.captures:
            recon.commit(np.asarray(c.pos_enu, dtype=np.float64), float(c.yaw_rad),
                         float(c.gimbal_pitch_rad))
    return float(recon.coverage_fraction())


def view_key(vid: str, cap: Any) -> ViewKey:
    """Identity of a capture of a vehicle (time in ms, position in mm, angles in urad)."""
    p = np.round(np.asarray(cap.pos_enu, dtype=np.float64) * _MM).astype(np.int64)
    return (str(vid), round(float(cap.t_s) * _MM), int(p[0]), int(p[1]), int(p[2]),
            round(float(cap.yaw_rad) * _URAD), round(float(cap.gimbal_pitch_rad) * _URAD))


def _commit(recon: Any, views: Sequence[View]) -> None:
    for _, c in views:
        recon.commit(np.asarray(c.pos_enu, dtype=np.float64), float(c.yaw_rad),
                     float(c.gimbal_pitch_rad))


@dataclass
class Chain:
    """A ReconState with ``keys`` (their order) committed on the pristine state."""

    recon: Any
    keys: list[ViewKey]
    index: dict[ViewKey, int] = field(default_factory=dict)

    def __post_init__(self) -> None:
        self.index = {k: i for i, k in enumerate(self.keys)}


def chain_views(plan: Plan, vid: str) -> list[View]:
    """The chain of ``vid``: every other vehicle's captures by time (ties: plan order), then
    ``vid``'s own by time."""
    by_time = {str(v.id): sorted(v.captures, key=lambda c: float(c.t_s)) for v in plan.vehicles}
    every = sorted(((float(c.t_s), i, k, o, c) for i, (o, cs) in enumerate(by_time.items())
                    for k, c in enumerate(cs)), key=lambda x: x[:3])
    return [(o, c) for _, _, _, o, c in every if o != vid] + [(vid, c) for c in
                                                             by_time.get(vid, [])]


def chain_index(plan: Plan, dropped: Sequence[str]) -> dict[ViewKey, int]:
    """Canonical positions of the plan's captures when ``dropped`` leave: the chain of the first
    of them in the plan (empty without one)."""
    ids = {str(v.id) for v in plan.vehicles}
    vid = next((d for d in dropped if d in ids), None)
    if vid is None:
        return {}
    return {view_key(o, c): i for i, (o, c) in enumerate(chain_views(plan, vid))}


def canonical_order(chain_keys: dict[ViewKey, int] | None, views: Sequence[View]
                    ) -> list[View]:
    """The views in the chain's order (those in it), then the others in the given order."""
    keyed = [(view_key(vid, c), (vid, c)) for vid, c in views]
    if not chain_keys:
        return [v for _, v in keyed]
    inside = sorted(((chain_keys[k], v) for k, v in keyed if k in chain_keys),
                    key=lambda x: x[0])
    return [v for _, v in inside] + [v for k, v in keyed if k not in chain_keys]


def reference_start_state(pristine: Any, index: dict[ViewKey, int], views: Sequence[View]
                          ) -> Any:
    """The obviously correct start state: a copy of the pristine ReconState with ``views``
    committed one by one in the canonical order (``canonical_order``; index: ``chain_index``)."""
    recon = pristine.copy()
    _commit(recon, canonical_order(index, views))
    return recon


@dataclass
class ReplanBase:
    """The precomputed start of every re-plan of one flown plan (see the module docstring).

    plan: the plan it was built from; pristine: the prepared scene's ReconState (no view;
    shared, never changed here); coverage_full: the full plan's coverage; chains: per vehicle
    id, its chain.
    """

    plan: Plan
    pristine: Any
    coverage_full: float
    chains: dict[str, Chain]
    build_cpu_s: float = 0.0

    @classmethod
    def build(cls, plan: Plan, prep: Any, chains: bool = True) -> ReplanBase:
        """Precompute the visibility of the plan's candidates and captures, the full plan's
        coverage and (``chains``) every vehicle's chain. ``prep``: the plan's prepared scene
        (``planner.mission.prep.prepare``) with no view committed."""
        t0 = time.process_time()
        pristine = prep.recon
        if pristine.n_views:
            raise ValueError(f"the prepared scene has {pristine.n_views} views committed; a "
                             "re-plan base starts from none")
        caps = np.array([np.asarray(c.pos_enu, dtype=np.float64) for v in plan.vehicles
                         for c in v.captures]).reshape(-1, 3)
        pos = np.vstack([np.asarray(prep.candidates, dtype=np.float64).reshape(-1, 3), caps])
        prep.visibility.precompute(pos)
        cov = full_coverage(plan, prep)
        out: dict[str, Chain] = {}
        if chains:
            for v in plan.vehicles:
                order = chain_views(plan, str(v.id))
                recon = pristine.copy()
                _commit(recon, order)
                out[str(v.id)] = Chain(recon, [view_key(o, c) for o, c in order])
        base = cls(plan, pristine, cov, out, time.process_time() - t0)
        log.info("re-plan base of %d vehicles: %d positions' visibility, coverage %.3f, "
                 "%.1f s CPU", len(plan.vehicles), len(pos), cov, base.build_cpu_s)
        return base

    def chain_for(self, dropped: Sequence[str]) -> Chain | None:
        """The chain of the first dropped vehicle of the plan (None: no chain)."""
        return next((self.chains[d] for d in dropped if d in self.chains), None)

    def start_state(self, dropped: Sequence[str], views: Sequence[View]) -> Any:
        """A new ReconState equal to ``reference_start_state(pristine, chain_index(plan,
        dropped), views)`` for the plan it was built from, made from the chain of the first
        dropped vehicle: its longest prefix of wanted views kept (a copy rolled back), the
        other wanted views committed."""
        chain = self.chain_for(dropped)
        if chain is None:
            return reference_start_state(self.pristine, chain_index(self.plan, dropped), views)
        want: dict[ViewKey, int] = {}
        for vid, c in views:
            k = view_key(vid, c)
            want[k] = want.get(k, 0) + 1
        n = 0
        while n < len(chain.keys) and want.get(chain.keys[n], 0) > 0:
            want[chain.keys[n]] -= 1
            n += 1
        ordered = canonical_order(chain.index, views)
        recon = chain.recon.copy()
        recon.rollback(n)
        _commit(recon, ordered[n:])
        log.debug("re-plan start state: %d views of the chain kept, %d rolled back, %d "
                  "committed", n, len(chain.keys) - n, len(ordered) - n)
        return recon


__all__ = ["Chain", "ReplanBase", "View", "canonical_order", "chain_index", "chain_views",
           "full_coverage", "reference_start_state", "view_key"]
