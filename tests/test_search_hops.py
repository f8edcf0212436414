"""planner.search.hops, the search's hop model: the slower hops of ``hop_model`` "turn" are
continuous quintics within the limits, and a task behind the vehicle is reached with a shorter
path than with the former model ("cruise", every hop at cruise speed), measured here against it.
"""

from __future__ import annotations

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st
from search_helpers import demo_prep

from planner.params import PlannerParams
from planner.search import PathSearch, StartState, evaluate, hop_moves
from planner.traj import PiecewiseQuintic

PARAMS = PlannerParams()
LIM = PARAMS.limits
SP = PARAMS.search
CRUISE_MPS = SP.cruise_fraction * LIM.v_xy_mps


def _one(coeffs: np.ndarray, T_s: float) -> PiecewiseQuintic:
    c = np.zeros((1, 4, 6))
    c[0, :3] = coeffs
    return PiecewiseQuintic([0.0], [T_s], c)


coord = st.floats(-12.0, 12.0)


@settings(max_examples=60, deadline=None)
@given(st.tuples(coord, coord, st.floats(-2.0, 2.0)).map(np.array),
       st.floats(0.0, 1.0), st.floats(-np.pi, np.pi), st.floats(-0.3, 0.3),
       st.lists(st.tuples(coord, coord, st.floats(-5.0, 5.0)), min_size=1, max_size=6),
       st.tuples(coord, coord).map(np.array), st.sampled_from([None, 30.0, 90.0]),
       st.sampled_from([(0.5,), (0.5, 0.0), (0.7, 0.3, 0.0)]))
def test_every_hop_is_a_quintic_from_the_node_state_to_its_target_within_the_limits(
        pos, speed_frac, heading, climb_frac, targets, aim_xy, offer_deg, levels):
    vel = np.array([np.cos(heading), np.sin(heading), 0.0]) * speed_frac * CRUISE_MPS
    vel[2] = climb_frac * LIM.v_down_mps
    tg = pos + np.array(targets, dtype=float)
    tg = tg[np.linalg.norm(tg - pos, axis=1) > 1.0]
    if len(tg) == 0:
        return
    sp = SP.model_copy(update={"turn_offer_deg": offer_deg, "turn_speed_levels": levels})
    aim = np.array([aim_xy[0], aim_xy[1], pos[2]])
    hops = hop_moves(pos, vel, tg, aim, LIM, sp)
    k = len(tg)
    assert np.array_equal(hops.rows[:k], np.arange(k))
    assert set(hops.rows.tolist()) == set(range(k))
    if offer_deg is None:  # every target gets every slower level
        assert len(hops.rows) == k * (1 + len(sp.turn_speed_levels))
    for i in range(len(hops.rows)):
        c, T = hops.coeffs[i][None], np.array([[0.0, hops.T_s[i]]])
        p, v, a = (evaluate(c, T, o)[0] for o in range(3))
        assert np.allclose(p[0], pos, atol=1e-9) and np.allclose(v[0], vel, atol=1e-9)
        assert np.allclose(a[0], 0.0, atol=1e-9)
        assert np.allclose(p[1], tg[hops.rows[i]], atol=1e-6)
        assert np.allclose(v[1], hops.v1[i], atol=1e-6)
        assert np.allclose(a[1], 0.0, atol=1e-6)
        # the end velocity is along the chord, at cruise or one of the slower levels
        chord = tg[hops.rows[i]] - pos
        cruise = hops.v1[hops.rows[i]]
        assert np.allclose(np.cross(hops.v1[i], chord), 0.0, atol=1e-9)
        level = np.linalg.norm(hops.v1[i]) / max(np.linalg.norm(cruise), 1e-12)
        assert min(abs(level - f) for f in (1.0, *sp.turn_speed_levels)) < 1e-9
        if hops.ok[i]:
            assert _one(hops.coeffs[i], float(hops.T_s[i])).check_limits(LIM) == []


def test_the_cruise_model_offers_the_cruise_hops_only():
    pos, vel = np.zeros(3), np.array([CRUISE_MPS, 0.0, 0.0])
    tg = np.array([[-8.0, 2.0, 0.0], [9.0, 1.0, 0.0]])
    aim = np.array([-40.0, 0.0, 0.0])
    old = hop_moves(pos, vel, tg, aim, LIM, SP.model_copy(update={"hop_model": "cruise"}))
    assert np.array_equal(old.rows, [0, 1])
    new = hop_moves(pos, vel, tg, aim, LIM, SP)
    # both targets turn (the first is behind, the task behind the second): both get the levels
    assert len(new.rows) == 2 * (1 + len(SP.turn_speed_levels))
    assert np.array_equal(new.coeffs[:2], old.coeffs) and np.array_equal(new.T_s[:2], old.T_s)


def _path_search(prep, hop_model: str) -> PathSearch:
    params = prep.params.model_copy(update={"search": prep.params.search.model_copy(
        update={"hop_model": hop_model})})
    return PathSearch(prep.candidates, prep.space.clearance_m, prep.space.error_bound_m,
                      prep.recon, *prep.camera.directions(), params, prep.search.d_ext,
                      prep.search.r_neib, prep.c_ref)


def _length(start: np.ndarray, steps) -> float:
    pts = np.array([start] + [s.end_pos for s in steps])
    return float(np.linalg.norm(np.diff(pts, axis=0), axis=1).sum())


def test_a_task_behind_the_vehicle_is_reached_by_a_shorter_path_than_with_cruise_hops():
    """Demo, a vehicle flying west at cruise over the tower's north side with its task 30 m
    behind it (east-south-east): with the slower hops it slows, turns and flies back; with the
    cruise hops it can only turn in wide arcs. Both paths reach the task and are continuous,
    within the limits."""
    prep = demo_prep()
    start = np.array([0.0, 50.0, 30.0])
    state = StartState(start, np.array([-CRUISE_MPS, 0.0, 0.0]), np.zeros(3), 0.0, None)
    task = np.array([30.0, 40.0])
    d_end_m = 12.0
    lengths = {}
    for model in ("cruise", "turn"):
        with _path_search(prep, model) as ps:
            res = ps.search(state, task, [], [], d_end_m)
        assert res.reached, (model, res.reason)
        assert np.linalg.norm(res.steps[-1].end_pos[:2] - task) <= d_end_m
        c = np.zeros((len(res.steps), 4, 6))
        c[:, :3] = [s.coeffs for s in res.steps]
        T = np.array([s.T_s for s in res.steps])
        tr = PiecewiseQuintic(np.concatenate([[0.0], np.cumsum(T)[:-1]]), T, c)
        assert tr.check_limits(prep.params.limits) == []
        # C2 at every joint: each step starts in the state the one before ends in
        prev = (start, state.vel, np.zeros(3))
        for s in res.steps:
            tau = np.array([[0.0, s.T_s]])
            got = [evaluate(s.coeffs[None], tau, o)[0] for o in range(3)]
            for o in range(3):
                assert np.allclose(got[o][0], prev[o], atol=1e-6)
            prev = (got[0][1], got[1][1], got[2][1])
        lengths[model] = _length(start, res.steps)
    assert lengths["turn"] < lengths["cruise"], lengths
