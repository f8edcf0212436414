"""planner.yardstick.matched: a curve's figures read off at another method's coverage (linear
between neighbours at the first crossing, no extrapolation). Coverages are binary fractions, so
every expected value is exact."""

from __future__ import annotations

import math

import pytest

from planner.yardstick import Bracket, coverage_bracket, value_at_coverage

COV = [0.875, 0.9375, 0.96875]
PHOTOS = [600, 700, 1000]


def test_linear_between_the_two_neighbours():
    assert coverage_bracket(COV, 0.90625) == Bracket(0, 1, 0.5)
    assert value_at_coverage(COV, PHOTOS, 0.90625) == 650.0
    assert value_at_coverage(COV, PHOTOS, 0.953125) == 850.0
    # a quarter of the way from 0.9375 to 0.96875
    assert value_at_coverage(COV, PHOTOS, 0.9453125) == 775.0


def test_a_point_exactly_at_the_coverage_gives_its_own_value():
    assert coverage_bracket(COV, 0.875) == Bracket(0, 0, 0.0)
    assert value_at_coverage(COV, PHOTOS, 0.875) == 600.0
    assert value_at_coverage(COV, PHOTOS, 0.9375) == 700.0
    assert value_at_coverage(COV, PHOTOS, 0.96875) == 1000.0
    # a flat stretch at the coverage: its first point
    assert coverage_bracket([0.875, 0.9375, 0.9375], 0.9375) == Bracket(1, 1, 0.0)


def test_no_extrapolation_below_or_above_the_curve():
    assert coverage_bracket(COV, 0.87) is None
    assert value_at_coverage(COV, PHOTOS, 0.87) is None
    assert value_at_coverage(COV, PHOTOS, 0.97) is None
    assert value_at_coverage([0.875], [600], 0.9) is None
    assert value_at_coverage([0.875], [600], 0.875) == 600.0


def test_a_dipping_curve_is_read_at_its_first_crossing():
    # the third point covers less than the second (a larger target, fewer held-out samples)
    cov = [0.875, 0.9375, 0.90625, 0.96875]
    photos = [600, 700, 800, 1000]
    # 0.921875 is crossed by 0-1 (going up) and by 1-2 (going down): the first, fewest photos
    assert coverage_bracket(cov, 0.921875) == Bracket(0, 1, 0.75)
    assert value_at_coverage(cov, photos, 0.921875) == 675.0
    # above the dip's top only the last segment reaches it
    assert coverage_bracket(cov, 0.953125) == Bracket(2, 3, 0.75)
    assert value_at_coverage(cov, photos, 0.953125) == 950.0


def test_bad_input_is_refused():
    with pytest.raises(ValueError, match="no point"):
        coverage_bracket([], 0.9)
    with pytest.raises(ValueError, match="finite"):
        coverage_bracket([0.875, math.nan], 0.9)
    with pytest.raises(ValueError, match="finite"):
        coverage_bracket(COV, math.inf)
    with pytest.raises(ValueError, match="2 values for 3"):
        value_at_coverage(COV, [1, 2], 0.9)
