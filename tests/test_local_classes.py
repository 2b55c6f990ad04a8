"""Local homotopy classes (planner.neighbours / neighbour_radius) and the game's absent pairs."""

import dataclasses as dc

import numpy as np
import pytest

from drake_homogame.config import PlannerConfig, Scenario, ScenarioError, validate_scenario
from drake_homogame.game.homotopy_game import same_class, switching_penalty
from drake_homogame.game.ocp import PAIR_DISTANCE, PAIR_DROPPED, PAIR_HOMOTOPY, pair_modes
from drake_homogame.game.sqp_rti import SqpRtiOcp
from drake_homogame.homotopy.planner import neighbourhood, plan_agent
from drake_homogame.homotopy.signatures import ABSENT
from drake_homogame.scenarios import along_straight_lines, random_agents

STEP = 0.05

# Pi_valid^i's codes per agent from the dense class search over all N - 1 others (the code
# before local classes), at 30 % of the way along the straight lines of random_agents(n, seed).
TODAY = {(3, 0): (((-1, 0), (0, 1)), ((0, 0),), ((0, 0), (-1, 0))),
         (3, 1): (((0, -1), (1, 0)), ((0, 0), (-1, 0)), ((0, 0),)),
         (4, 0): (((-1, 0, 0), (0, 1, 1)), ((1, 0, 0), (0, -1, -1)), ((0, 0, 0),), ((0, 0, 0),)),
         (4, 1): (((0, 0, -1), (1, 1, 0)), ((0, 0, 0), (1, 0, 0)), ((0, 0, 0),), ((1, 0, 0), (0, 0, -1))),
         (5, 0): (((0, -1, 0, -1), (1, 0, 1, 0)), ((0, 1, 1, 0), (-1, 0, 0, -1)),
                  ((0, 0, -1, 0), (1, 1, 0, 1)), ((0, 0, 0, 0),), ((0, 0, -1, 0), (1, 1, 0, 1))),
         (5, 1): (((0, 0, 0, 0),), ((0, 0, 1, 0), (-1, -1, 0, -1)), ((0, 0, 0, 0), (-1, 0, -1, -1)),
                  ((0, 0, 0, 0),), ((0, 0, 0, 0),))}


def _configuration(n, seed, fraction=0.3):
    agents = random_agents(n, seed)
    return along_straight_lines(agents, fraction), np.array([a.goal for a in agents])


@pytest.mark.parametrize("radius", [0.0, 100.0])
@pytest.mark.parametrize("key", sorted(TODAY))
def test_with_every_agent_a_neighbour_the_classes_are_todays(key, radius):
    n, seed = key
    pos, goals = _configuration(n, seed)
    params = PlannerConfig(neighbour_radius=radius)  # 100 m: every agent, by the radius path
    for i in range(n):
        paths = plan_agent(i, pos, goals[i], params, STEP)
        assert tuple(p.codes for p in paths) == TODAY[key][i]
        assert all(p.others == tuple(j for j in range(n) if j != i) for p in paths)


def test_a_far_agent_adds_no_entry_to_a_signature():
    pos, goals = _configuration(4, 0)
    far = np.vstack([pos, [[40.0, 40.0]]])
    names = ["R1", "R2", "R3", "R4", "far"]
    params = PlannerConfig(neighbour_radius=5.0)
    for i in range(4):
        near = plan_agent(i, pos, goals[i], params, STEP)
        paths = plan_agent(i, far, goals[i], params, STEP)
        assert all("far" not in p.signature(names) and 4 not in p.others for p in paths)
        assert [p.codes for p in paths] == [p.codes for p in near]


def test_the_neighbourhood_is_the_agents_nearest_to_the_line():
    pos = np.array([[0.0, 0.0], [2.0, 0.5], [4.0, -3.0], [6.0, 1.0], [3.0, 6.0]])
    goal = np.array([8.0, 0.0])
    assert neighbourhood(0, pos, goal, PlannerConfig(neighbours=2)) == (1, 3)
    assert neighbourhood(0, pos, goal, PlannerConfig(neighbours=7)) == (1, 2, 3, 4)
    assert neighbourhood(0, pos, goal, PlannerConfig(neighbours=7, neighbour_radius=2.0)) == (1, 3)
    paths = plan_agent(0, pos, goal, PlannerConfig(neighbours=2), STEP)
    assert all(p.others == (1, 3) and len(p.codes) == 2 for p in paths)


def test_the_planners_work_at_twelve_agents_is_bounded_by_a_polynomial():
    """States reached (and expanded) summed over the N agents <= N V^2 with V = 4 (N - 1) + 2
    the most graph nodes an agent can have: O(N^3), against N V 3^(N-1) (~10^8 at N = 12)
    for the dense search over every other agent."""
    n = 12
    V = 4 * (n - 1) + 2
    for seed in (0, 1):
        for fraction in (0.0, 0.25):
            pos, goals = _configuration(n, seed, fraction)
            work = {}
            for i in range(n):
                paths = plan_agent(i, pos, goals[i], PlannerConfig(), STEP, work)
                assert paths and all(len(p.others) == 7 for p in paths)
            assert work["expanded"] <= work["states"] <= n * V ** 2


def test_neighbour_fields_are_validated():
    for field, value in (("neighbours", 0), ("neighbours", 21), ("neighbour_radius", -1.0)):
        s = Scenario(agents=random_agents(3, 0))
        setattr(s.planner, field, value)
        with pytest.raises(ScenarioError, match=f"planner.{field}"):
            validate_scenario(s)


def test_an_absent_pair_is_no_switch():
    prev = np.array([[1.0, -1.0, ABSENT], [0.0, 0.0, 0.0]])
    same = np.array([[1.0, ABSENT, 1.0], [0.0, 0.0, 0.0]])
    other = np.array([[-1.0, ABSENT, 1.0], [0.0, 0.0, 0.0]])
    assert same_class(prev[0], same[0]) and not same_class(prev[0], other[0])
    available = [{tuple(same[0]), tuple(other[0])}, {tuple(same[1])}]
    assert switching_penalty(same, prev, available, 100.0) == 0.0
    assert switching_penalty(other, prev, available, 100.0) == 100.0


def test_the_game_has_no_homotopy_row_for_an_absent_pair(crossing):
    absent = np.zeros((3, 3), bool)
    absent[0, 1] = True                 # 1 outside 0's neighbourhood, 0 inside 1's: dropped
    absent[1, 2] = absent[2, 1] = True  # both ways: the baseline's distance row, once
    rti = SqpRtiOcp(3, crossing.control, crossing.limits, crossing.weights, crossing.game,
                    "homotopy", 1.0, 1e-6)
    modes = dict(zip(rti.pairs, pair_modes(rti.pairs, absent)))
    assert modes[(0, 1)] == PAIR_DROPPED and modes[(1, 0)] == PAIR_HOMOTOPY
    assert modes[(1, 2)] == PAIR_DISTANCE and modes[(2, 1)] == PAIR_DROPPED
    from drake_homogame.game.homotopy_game import HomotopyGame
    from drake_homogame.homotopy import homotopy_plan

    x0 = np.array([a.start for a in crossing.agents])
    goals = np.array([a.goal for a in crossing.agents])
    x0[:, :2] += 0.3 * (goals - x0[:, :2])
    c = crossing.control
    plan = homotopy_plan(x0[:, :2], goals, crossing.planner, crossing.prefilter, c.v_ref * c.dt, c.dt)
    refs = HomotopyGame(crossing).references(x0, plan.top[0])
    X, U = rti.guess_from_references(x0, refs)
    for _ in range(15):
        sol = rti.solve(x0, refs, X, U, absent=(absent, np.zeros((3, 0), bool)))
        X, U = sol.states, sol.commands
    assert sol.success
    # every pair still kept apart: by g_h one way, or the distance row
    for i, j in ((0, 1), (1, 2), (0, 2)):
        d = np.linalg.norm(X[i, 1:, :2] - X[j, 1:, :2], axis=1)
        assert d.min() >= 0.95


def test_the_game_solves_each_candidate_with_its_absent_pairs(monkeypatch):
    """Every Pi_top candidate's solve gets its own absent pairs (``HomotopyGame.absent_pairs``:
    no g_h row for an agent outside a player's neighbourhood); the free candidate none."""
    import drake_homogame.game.homotopy_game as hg
    from drake_homogame.config import apply_overrides
    from drake_homogame.homotopy import homotopy_plan
    from drake_homogame.scenarios import random_scenario

    scenario = apply_overrides(random_scenario(10, 0), ["planner.neighbours=3"])
    x = np.array([a.start for a in scenario.agents])
    goals = np.array([a.goal for a in scenario.agents])
    x[:, :2] += 0.3 * (goals - x[:, :2])
    c = scenario.control
    plan = homotopy_plan(x[:, :2], goals, scenario.planner, scenario.prefilter, c.v_ref * c.dt, c.dt)
    seen = []
    original = hg.solve_warm_then_cold

    def recording(ocp, x_init, references, warm, steps=(), obstacles=None, retry=True, patient=False, absent=None,
                  first_control=None):
        seen.append((references, patient, absent))
        return original(ocp, x_init, references, warm, steps, obstacles, retry, patient, absent, first_control)

    monkeypatch.setattr(hg, "solve_warm_then_cold", recording)
    game = hg.HomotopyGame(scenario)
    game.step(x, game.initial_memory(), plan)
    free = hg.candidate_references(x, game.straight_paths, c)
    top = [r for r in seen if not np.array_equal(r[0], free)]
    assert top and any(r[0].shape for r in top)
    assert all(r[1] is False for r in seen)  # a first solve is never a patient one
    for refs, _, absent in top:
        k = next(k for k, cand in enumerate(plan.top) if np.array_equal(game.references(x, cand), refs))
        expected = game.absent_pairs(plan.top[k])
        assert absent is not None and expected[0].any()
        np.testing.assert_array_equal(absent[0], expected[0])
    assert all(r[2] is None for r in seen if np.array_equal(r[0], free))
