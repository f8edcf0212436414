"""The one "may the camera take a photo at t?" test (planner.traj.capture_spacing.interval_clear),
used by a search's viewpoints (planner.mission.legs), the mid-segment photos
(planner.traj.refit.mid_captures) and the re-aiming pass (planner.mission.reaim_captures):

- it is its obviously correct twin (every earlier photo compared, not only the neighbours) on
  random photo times, boundary cases (a gap of exactly the interval, and just under it) included;
- a gap of exactly the interval is clear, one a microsecond short is not.
"""

from __future__ import annotations

from hypothesis import given, settings
from hypothesis import strategies as st

from planner.traj import INTERVAL_SLACK_S, interval_clear


def _twin(times_s: list[float], t_s: float, interval_s: float) -> bool:
    return all(abs(t - t_s) >= interval_s - INTERVAL_SLACK_S for t in times_s)


_TIME = st.floats(0.0, 600.0, allow_nan=False)


@st.composite
def _case(draw: st.DrawFn) -> tuple[list[float], float, float]:
    times = sorted(draw(st.lists(_TIME, max_size=12)))
    interval = draw(st.floats(0.1, 5.0))
    if times and draw(st.booleans()):  # at (or within float noise of) a photo +- the interval
        base = draw(st.sampled_from(times))
        off = draw(st.sampled_from([-1.0, 1.0])) * interval
        t = base + off + draw(st.sampled_from([0.0, 1e-12, -1e-12, 1e-6, -1e-6]))
    else:
        t = draw(_TIME)
    return times, t, interval


@settings(max_examples=400, deadline=None)
@given(_case())
def test_interval_clear_is_its_twin(case: tuple[list[float], float, float]) -> None:
    times, t, interval = case
    assert interval_clear(times, t, interval) == _twin(times, t, interval)


def test_a_gap_of_the_interval_is_clear_and_one_short_of_it_is_not() -> None:
    assert interval_clear([], 3.0, 2.0)
    assert interval_clear([1.0, 5.0], 3.0, 2.0)
    assert not interval_clear([1.0, 5.0], 3.0 - 1e-6, 2.0)
    assert not interval_clear([1.0, 5.0], 3.0 + 1e-6, 2.0)
    assert not interval_clear([1.0], 1.0, 2.0)
