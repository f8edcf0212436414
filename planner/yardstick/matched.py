"""A method's figures at another method's coverage, read off its coverage curve (issue 13,
part 2: "no more photos than TSP for the same coverage", measured in the direction where the
other method is run further, not where ours is cut down).

A curve is a method run at several values of its stopping target (TSP: ``recon.target_fraction``),
in increasing order of that target; each point has its held-out coverage (planner.yardstick.holdout)
and the figures to compare (photos, max mission time, energy). ``coverage_bracket`` finds where the
curve FIRST reaches a coverage: the first pair of neighbours (i, i + 1) with coverage[i] < at <=
coverage[i + 1] (or a point exactly at it), so a curve that dips (a larger target covering a little
less on the held-out samples) is read at its first crossing, the one with the fewest photos: the
reading most favourable to the curve's method. ``value_at_coverage`` interpolates a figure linearly
between those two neighbours. There is no extrapolation: a coverage below the curve's first point
(unless equal to it) or above every point gives None.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass


@dataclass(frozen=True)
class Bracket:
    """Where a curve reaches a coverage: value = (1 - weight) * v[lo] + weight * v[hi]
    (lo == hi, weight 0 when a point is exactly at it)."""

    lo: int
    hi: int
    weight: float


def _check(coverage: Sequence[float], at: float) -> None:
    if not coverage:
        raise ValueError("the curve has no point")
    if not all(math.isfinite(c) for c in coverage) or not math.isfinite(at):
        raise ValueError(f"coverages must be finite, got {list(coverage)!r} and {at!r}")


def coverage_bracket(coverage: Sequence[float], at: float) -> Bracket | None:
    """The first place where the curve's ``coverage`` (points in curve order) reaches ``at``,
    or None when it never does between its points (no extrapolation)."""
    _check(coverage, at)
    if coverage[0] == at:
        return Bracket(0, 0, 0.0)
    if coverage[0] > at:
        return None  # the curve starts above it: reading it off would extrapolate
    for i in range(len(coverage) - 1):
        c0, c1 = coverage[i], coverage[i + 1]
        if c1 == at:
            return Bracket(i + 1, i + 1, 0.0)
        if c0 < at < c1:
            return Bracket(i, i + 1, (at - c0) / (c1 - c0))
    return None


def value_at_coverage(coverage: Sequence[float], values: Sequence[float], at: float
                      ) -> float | None:
    """``values`` (one per curve point) interpolated linearly at the curve's first reaching of
    coverage ``at`` (``coverage_bracket``); None when the curve does not reach it between its
    points."""
    if len(values) != len(coverage):
        raise ValueError(f"{len(values)} values for {len(coverage)} curve points")
    b = coverage_bracket(coverage, at)
    if b is None:
        return None
    return (1.0 - b.weight) * float(values[b.lo]) + b.weight * float(values[b.hi])


__all__ = ["Bracket", "coverage_bracket", "value_at_coverage"]
