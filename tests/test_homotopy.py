"""Homotopy planner (Algorithm 1) and H-signatures."""

import numpy as np

from drake_homogame.config import PlannerConfig
from drake_homogame.homotopy import h_signature, plan_agent, winding_codes
from drake_homogame.homotopy.planner import build_agent_graph, smooth_and_discretize

STEP = 0.05  # v_ref * dt with the defaults
P = PlannerConfig()


def test_signature_of_hand_made_paths():
    start, goal = np.array([-3.0, 0.0]), np.array([3.0, 0.0])
    obstacle = {"B": (0.0, 0.0)}
    below = np.array([start, [0.0, -1.0], goal])   # keeps B on its left
    above = np.array([start, [0.0, 1.0], goal])    # keeps B on its right
    assert h_signature(below, obstacle) == {"B": "CCW"}
    assert h_signature(above, obstacle) == {"B": "CW"}
    assert h_signature(np.array([start, goal]), {"B": (0.0, 4.0)}) == {"B": "S"}
    # Off the straight line: the straight side is S, the far side CW or CCW.
    assert h_signature(below, {"B": (0.0, 0.5)}) == {"B": "S"}
    assert h_signature(above, {"B": (0.0, -0.5)}) == {"B": "S"}
    assert h_signature(np.array([start, [0.0, 2.0], goal]), {"B": (0.0, 0.5)}) == {"B": "CW"}
    assert h_signature(np.array([start, [0.0, -2.0], goal]), {"B": (0.0, -0.5)}) == {"B": "CCW"}


def test_signature_is_exact_for_coarse_and_dense_paths():
    centers = np.array([[0.0, 0.0], [1.0, 2.0]])
    coarse = np.array([[-3.0, 0.0], [0.0, -1.2], [3.0, 0.0]])
    t = np.linspace(0, 1, 400)
    dense = np.column_stack([-3 + 6 * t, -1.2 * np.sin(np.pi * t)])
    np.testing.assert_array_equal(winding_codes(coarse, centers), winding_codes(dense, centers))


def test_smoothing_keeps_the_signature():
    centers = np.array([[0.0, 0.0]])
    polyline = np.array([[-3.0, 0.0], [-1.0, 1.5], [1.0, 1.5], [3.0, 0.0]])
    codes = winding_codes(polyline, centers)
    pts = smooth_and_discretize(polyline, codes, centers, np.array([1.0]), P, STEP)
    assert len(pts) > len(polyline) and np.ptp(np.diff(pts, axis=0)) > 0  # really a new curve
    np.testing.assert_array_equal(winding_codes(pts, centers), codes)
    assert h_signature(pts, {"B": (0.0, 0.0)}) == {"B": "CW"}


def _random_configuration(rng, n):
    """Positions and goals for n agents, each start/goal >= 2r from the others' positions."""
    r = P.clearance
    while True:
        pos = rng.uniform(-4, 4, (n, 2))
        goals = rng.uniform(-4, 4, (n, 2))
        d_pos = np.linalg.norm(pos[:, None] - pos[None], axis=-1)
        d_goal = np.linalg.norm(goals[:, None] - pos[None], axis=-1)
        np.fill_diagonal(d_pos, np.inf)
        np.fill_diagonal(d_goal, np.inf)
        if d_pos.min() >= 2 * r and d_goal.min() >= 2 * r and np.all(np.linalg.norm(goals - pos, axis=1) > 2):
            return pos, goals


def test_random_configurations_give_clear_distinct_paths_to_the_goal():
    rng = np.random.default_rng(42)
    checked = 0
    for trial in range(200):
        n = 3 + trial % 3
        pos, goals = _random_configuration(rng, n)
        for i in range(n):
            paths = plan_agent(i, pos, goals[i], P, STEP)
            assert paths, (trial, i)
            others = pos[[j for j in range(n) if j != i]]
            classes = [p.codes for p in paths]
            assert len(set(classes)) == len(classes)
            for p in paths:
                np.testing.assert_allclose(p.points[0], pos[i], atol=1e-9)
                np.testing.assert_allclose(p.points[-1], goals[i], atol=1e-9)
                if not p.clear:
                    continue
                d = np.linalg.norm(p.points[:, None] - others[None], axis=-1)
                assert d.min() >= P.clearance - 1e-6, (trial, i, p.codes)
                np.testing.assert_array_equal(winding_codes(p.points, others), p.codes)
                spacing = np.linalg.norm(np.diff(p.points, axis=0), axis=1)[:-1]
                np.testing.assert_allclose(spacing, STEP, rtol=0.01)
                checked += 1
    assert checked > 600


def test_all_four_classes_around_two_separate_agents():
    pos = np.array([[-4.0, 0.0], [-1.5, 0.0], [1.5, 0.0]])
    paths = plan_agent(0, pos, np.array([4.0, 0.0]), P, STEP)
    names = ["A", "B", "C"]
    found = {tuple(p.signature(names).values()) for p in paths}
    assert found == {("CW", "CW"), ("CW", "CCW"), ("CCW", "CW"), ("CCW", "CCW")}


def test_touching_agents_form_a_composite_obstacle():
    pos = np.array([[-4.0, 0.0], [0.0, 0.45], [0.0, -0.45]])
    graph = build_agent_graph(0, pos, np.array([4.0, 0.0]), P)
    assert graph.composite == ((1, 2),)
    paths = plan_agent(0, pos, np.array([4.0, 0.0]), P, STEP)
    assert paths
    for p in paths:
        # Passing between B (above the line) and C (below) would be class (S, S).
        assert p.codes != (0, 0)
        near_x = p.points[np.abs(p.points[:, 0]) < 0.05]
        assert np.all(np.abs(near_x[:, 1]) > 0.45)
