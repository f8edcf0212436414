"""The search's data (planner.search.hybrid_astar): where a search starts (``StartState``), the
steps it returns (``Step``, ``SearchResult``), its node store, and what it asks of the
reconstructability model (``ContributionSource``, ``ClearanceFn``).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Protocol

from planner.arrays import FloatArray

ClearanceFn = Callable[[FloatArray], FloatArray]


class ContributionSource(Protocol):
    """What the search needs of planner.recon.reconstructability.ReconState."""

    def query(self, pos: FloatArray, cap_h: float | None = None
              ) -> tuple[FloatArray, int]: ...


@dataclass
class StartState:
    """A vehicle's end state where a search starts. pos/vel/acc: (3,) ENU SI; yaw of the last
    capture (None: free); t_s mission time."""

    pos: FloatArray
    vel: FloatArray
    acc: FloatArray
    t_s: float
    yaw_rad: float | None = None


@dataclass
class Step:
    """One quintic segment of the result, ending at a viewpoint (cand >= 0) or a transit point."""

    coeffs: FloatArray  # (3, 6)
    T_s: float
    end_pos: FloatArray
    end_vel: FloatArray
    cand: int
    yaw_rad: float | None
    pitch_rad: float | None
    c: float


@dataclass
class SearchResult:
    steps: list[Step]
    reached: bool
    expansions: int
    reason: str


@dataclass
class _Nodes:
    pos: list[FloatArray] = field(default_factory=list)
    vel: list[FloatArray] = field(default_factory=list)
    t_end: list[float] = field(default_factory=list)
    parent: list[int] = field(default_factory=list)
    cand: list[int] = field(default_factory=list)
    views: list[int] = field(default_factory=list)
    sum_c: list[float] = field(default_factory=list)
    energy: list[float] = field(default_factory=list)
    yaw: list[float | None] = field(default_factory=list)
    pitch: list[float | None] = field(default_factory=list)
    c: list[float] = field(default_factory=list)
    coeffs: list[FloatArray | None] = field(default_factory=list)
    T: list[float] = field(default_factory=list)

    def add(self, *, pos: FloatArray, vel: FloatArray, t_end: float, parent: int, cand: int,
            views: int, sum_c: float, energy: float, yaw: float | None, pitch: float | None,
            c: float, coeffs: FloatArray | None, T: float) -> int:
        """Append one node (every field given); returns its id. Written out field by field
        (the search adds ~15 000 nodes a town plan)."""
        self.pos.append(pos)
        self.vel.append(vel)
        self.t_end.append(t_end)
        self.parent.append(parent)
        self.cand.append(cand)
        self.views.append(views)
        self.sum_c.append(sum_c)
        self.energy.append(energy)
        self.yaw.append(yaw)
        self.pitch.append(pitch)
        self.c.append(c)
        self.coeffs.append(coeffs)
        self.T.append(T)
        return len(self.pos) - 1


__all__ = ["ClearanceFn", "ContributionSource", "SearchResult", "StartState", "Step"]
