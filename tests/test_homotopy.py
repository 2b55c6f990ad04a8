"""Homotopy planner (Algorithm 1) and H-signatures."""

import numpy as np

from drake_homogame.config import PlannerConfig
from drake_homogame.homotopy import h_signature, plan_agent, plan_all, winding_codes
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


def test_the_class_search_gives_every_class_of_the_walks_with_its_shortest_walk():
    """Against listing every walk start -> goal of at most 4 edges of the graph, each prefix
    within one turn of every obstacle (the search's partial classes): the same classes, each
    with the shortest walk's length."""
    from drake_homogame.homotopy.planner import _class_search
    from drake_homogame.homotopy.signatures import segment_angles
    from drake_homogame.references import arc_lengths

    rng = np.random.default_rng(7)
    max_edges = 4
    for trial in range(20):
        n = 3 + trial % 2
        pos, goals = _random_configuration(rng, n)
        graph = build_agent_graph(0, pos, goals[0], P)
        nodes, edges, centers = graph.nodes, graph.edges, pos[1:]
        A0 = segment_angles(nodes[0], nodes, centers)
        turns = np.rint((A0[:, None] + segment_angles(nodes[:, None], nodes[None], centers) - A0[None])
                        / (2 * np.pi)).astype(int).tolist()  # (V, V, m): the triangle (start, u, v)
        shortest = {}

        def walk(u, partial, length, edges_left):
            if u == 1:
                shortest[partial] = min(shortest.get(partial, np.inf), length)
                return
            for v in np.flatnonzero(edges[u]).tolist() if edges_left else ():
                step = tuple(a + b for a, b in zip(partial, turns[u][v]))
                if all(abs(c) <= 1 for c in step):
                    walk(v, step, length + float(np.hypot(*(nodes[v] - nodes[u]))), edges_left - 1)

        walk(0, (0,) * len(centers), 0.0, max_edges)
        found = _class_search(graph, centers, max_edges)
        assert set(found) == set(shortest), trial
        for code, path in found.items():
            assert path[0] == 0 and path[-1] == 1 and all(edges[a, b] for a, b in zip(path, path[1:]))
            assert len(path) - 1 <= max_edges
            assert abs(arc_lengths(nodes[path])[-1] - shortest[code]) < 1e-9, (trial, code)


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


def _crossing_in_front():
    """Agent A drives east along y = 0; B stands on A's line 1.5 m ahead, walking north at
    v_ref: when A gets there (3 s later), B is 1.5 m clear of the line."""
    from drake_homogame.config import ControlConfig

    positions = np.array([[-3.0, 0.0], [-1.5, 0.0]])
    goals = np.array([[3.0, 0.0], [-1.5, 4.0]])
    return positions, goals, ControlConfig()


def test_an_agent_that_will_have_crossed_does_not_remove_the_straight_class():
    from drake_homogame.homotopy import predicted_encounters

    positions, goals, control = _crossing_in_front()
    seen = predicted_encounters(positions, goals, None, control)
    assert seen[0, 1, 1] > 1.0   # A meets B where B will be: well north of A's line
    paths = plan_all(positions, goals, P, STEP, seen=seen)[0]
    straight = [p for p in paths if p.codes == (0,)]
    assert straight and straight[0].length == np.linalg.norm(goals[0] - positions[0])
    assert np.abs(straight[0].points[:, 1]).max() < 1e-9
    # The paper's snapshot: B is a disk on A's line, so A has no straight class, only detours.
    frozen = plan_all(positions, goals, P, STEP)[0]
    assert all(p.codes != (0,) for p in frozen)
    assert min(p.length for p in frozen) > 6.3


def test_agents_meeting_head_on_are_placed_where_they_will_pass():
    from drake_homogame.config import ControlConfig
    from drake_homogame.homotopy import predicted_encounters

    positions = np.array([[-3.0, 0.0], [3.0, 0.05]])
    goals = np.array([[3.0, 0.0], [-3.0, 0.05]])
    seen = predicted_encounters(positions, goals, None, ControlConfig())
    np.testing.assert_allclose(seen[0, 1], [0.0, 0.05], atol=0.03)   # the meeting point
    names = ["A", "B"]
    sides = {p.signature(names)["B"] for p in plan_all(positions, goals, P, STEP, seen=seen)[0]}
    assert sides == {"S", "CW"}   # B just left of the line: keep it on the left (S, as the line) or right


def test_paper_snapshot_reproduces_the_classes_of_the_published_planner():
    """planner.others: snapshot on fixed configurations: the classes (codes, lengths) and the
    top-K the planner gave before predictions were added."""
    from drake_homogame.config import Scenario
    from drake_homogame.homotopy import homotopy_plan
    from drake_homogame.scenarios import along_straight_lines, random_agents

    s = Scenario(agents=random_agents(5, 7))
    s.planner.others = "snapshot"
    c = s.control
    goals = np.array([a.goal for a in s.agents])
    plan = homotopy_plan(along_straight_lines(s.agents, 0.35), goals, s.planner, s.prefilter,
                         c.v_ref * c.dt, c.dt)
    got = [[(p.codes, round(p.length, 3)) for p in paths] for paths in plan.per_agent]
    assert got == [
        [((0, 0, -1, -1), 5.995), ((1, 1, 0, 0), 6.235)],
        [((0, 0, 0, 0), 3.921), ((0, 0, 1, 1), 4.805)],
        [((0, 1, 0, 0), 4.609)],
        [((1, 0, 0, 0), 5.355), ((0, -1, -1, 0), 5.687), ((1, 0, 0, 1), 6.581)],
        [((1, 0, 0, 0), 6.197), ((0, -1, -1, -1), 6.767)]]
    assert [t.choice for t in plan.top] == [(1, 0, 0, 2, 0), (1, 0, 0, 1, 0), (1, 1, 0, 2, 0), (1, 0, 0, 0, 0)]


def test_the_smoothing_grid_is_numpys_linspace_to_the_last_bit():
    """``planner._grid`` replaces ``np.linspace(0, stop, num)`` in the smoothing (it must give
    the same floats, or the paths change with the numpy version)."""
    from drake_homogame.homotopy.planner import _grid
    rng = np.random.default_rng(3)
    for stop, num in zip(rng.uniform(1e-3, 40.0, 2000), rng.integers(2, 900, 2000)):
        np.testing.assert_array_equal(_grid(float(stop), int(num)), np.linspace(0.0, float(stop), int(num)))
    for stop, num in ((1.0, 2), (7.3, 235), (0.0, 5), (2.0, 1)):
        np.testing.assert_array_equal(_grid(stop, num), np.linspace(0.0, stop, num))


def test_a_goal_next_to_the_start_stays_the_paths_end():
    """Start and goal 1.1e-9 apart (not yet 'at the goal') round to the same node: the graph
    keeps both, so the path still ends at the goal."""
    positions = np.array([[6e-10, 6e-10], [3.0, 1.0]])
    goal = np.array([1.4e-9, 1.4e-9])
    for path in plan_agent(0, positions, goal, P, STEP):
        np.testing.assert_array_equal(path.points[-1], goal)
