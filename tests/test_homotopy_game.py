"""The homotopy-guided potential game: the OCP, candidates, switching penalty, closed loop."""

import json

import numpy as np
import pytest

from drake_homogame.cli import main
from drake_homogame.config import load_scenario
from drake_homogame.diagram import simulate
from drake_homogame.dynamics import rollout
from drake_homogame.game.homotopy_game import HomotopyGame
from drake_homogame.game.ocp import agent_cost, homotopy_constraint_values, potential
from drake_homogame.homotopy import homotopy_plan, winding_codes
from drake_homogame.metrics import compute_metrics
from drake_homogame.references import path_progress, points_at_arc_length, arc_lengths

from test_diagram import DIAGRAMS


def test_potential_property_for_unilateral_deviations(crossing):
    rng = np.random.default_rng(0)
    N, T, dt = 3, crossing.control.horizon, crossing.control.dt
    x0 = np.array([a.start for a in crossing.agents])
    refs = rng.uniform(-3, 3, (N, T + 1, 2))
    w = crossing.weights
    for trial in range(20):
        U = np.stack([np.column_stack([rng.uniform(0, 0.55, T), rng.uniform(-0.5, 0.5, T)]) for _ in range(N)])
        i = trial % N
        V = U.copy()
        V[i] = np.column_stack([rng.uniform(0, 0.55, T), rng.uniform(-0.5, 0.5, T)])
        X = np.stack([rollout(x0[n], U[n], dt) for n in range(N)])
        Y = np.stack([rollout(x0[n], V[n], dt) for n in range(N)])
        lam = 200.0  # the switching penalty is a constant of the candidate
        d_phi = potential(X, U, refs, w, lam) - potential(Y, V, refs, w, lam)
        d_j = agent_cost(X[i], U[i], refs[i], w) - agent_cost(Y[i], V[i], refs[i], w)
        assert d_phi == pytest.approx(d_j, rel=1e-9)


def _mid_crossing(scenario, fraction=0.35):
    x = np.array([a.start for a in scenario.agents])
    goals = np.array([a.goal for a in scenario.agents])
    x[:, :2] += fraction * (goals - x[:, :2])
    return x, goals


@pytest.mark.parametrize("fraction", [0.25, 0.3, 0.35])
def test_solved_candidates_satisfy_the_homotopy_constraints_and_keep_their_class(crossing, fraction):
    x, goals = _mid_crossing(crossing, fraction)
    c = crossing.control
    plan = homotopy_plan(x[:, :2], goals, crossing.planner, crossing.prefilter, c.v_ref * c.dt, c.dt)
    assert len(plan.top) >= 2
    game = HomotopyGame(crossing)
    margin = crossing.homotopy.beta_o * crossing.homotopy.r_o
    solved = 0
    for cand in plan.top:
        refs = game.references(x, cand)
        sol = game.ocp.solve(x, refs, *game.ocp.guess_from_references(x, refs))
        if not sol.success:
            continue
        solved += 1
        P = sol.states[:, 1:, :2]
        for i in range(3):
            for j in range(3):
                if i != j:
                    g, _, _ = homotopy_constraint_values(P[i], P[j], refs[i, 1:], margin, crossing.homotopy.epsilon)
                    assert g.max() <= 2e-3
        lim = crossing.limits
        assert sol.commands[..., 0].min() >= lim.v_min - 1e-6 and sol.commands[..., 0].max() <= lim.v_max + 1e-6
        assert np.abs(sol.commands[..., 1]).max() <= lim.omega_max + 1e-6
        # The predicted trajectory, continued along the rest of the candidate path to the
        # goal, is in the candidate's class with respect to every other agent.
        for i, path in enumerate(cand.paths):
            pts = path.points
            s_end = path_progress(pts, sol.states[i, -1, :2])
            rest = points_at_arc_length(pts, np.append(np.arange(s_end, arc_lengths(pts)[-1], 0.05), arc_lengths(pts)[-1]))
            full = np.vstack([sol.states[i, :, :2], rest])
            others = x[[j for j in range(3) if j != i], :2]
            assert tuple(winding_codes(full, others)) == path.codes
    assert solved >= 1


@pytest.fixture(scope="module")
def representative(tmp_path_factory):
    out = tmp_path_factory.mktemp("homotopy")
    assert main(["run", "--out", str(out)]) == 0  # homotopy is the default controller
    return json.loads((out / "metrics.json").read_text())


def test_representative_scenario_reaches_goals_without_collision(representative):
    m = representative
    assert m["controller"] == "homotopy"
    assert m["success"] and m["collisions"] == 0
    assert m["min_inter_agent_distance"] >= 0.95
    assert set(m["step_time_ms"]) == {"planner", "prefilter", "game", "total"}
    assert "class_switches" in m


@pytest.fixture(scope="module")
def first_nine_seconds():
    """The representative crossing's first 9 s (the crossing itself), lambda_pen 0 and 100."""
    results = {}
    for lam in (0.0, 100.0):
        scenario = load_scenario(DIAGRAMS / "three_robot_crossing.yaml")
        scenario.homotopy.lambda_pen = lam
        scenario.simulation.time_limit = 9.0
        results[lam] = simulate(scenario)
    return results


def test_every_class_switch_is_explained_by_the_penalised_costs(first_nine_seconds):
    result = first_nine_seconds[100.0]
    scenario = result.scenario
    d = result.diagnostics
    K = scenario.prefilter.top_k
    costs = np.stack([d[f"cost_{k}"] for k in range(K)], axis=1)
    penalties = np.stack([d[f"penalty_{k}"] for k in range(K)], axis=1)
    per_tick = np.diff(np.concatenate([[0.0], d["class_switches"]]))
    lam = scenario.homotopy.lambda_pen
    for t in np.flatnonzero(d["solved"] > 0.5):
        sel = int(d["selected"][t])
        assert costs[t, sel] == np.min(costs[t])         # the cheapest penalised candidate
        # Each agent penalised for leaving a still-available class is an agent that switched;
        # a tick without a switch carries no penalty.
        assert penalties[t, sel] / lam <= per_tick[t] + 1e-9
        if per_tick[t] == 0:
            assert penalties[t, sel] == 0
    assert compute_metrics(result)["class_switches"] == int(d["class_switches"][-1])


def test_switching_penalty_reduces_class_switches(first_nine_seconds):
    switches = {lam: int(r.diagnostics["class_switches"][-1]) for lam, r in first_nine_seconds.items()}
    assert switches[0.0] >= switches[100.0]


def test_irrational_agent_homotopy_succeeds_and_baseline_is_reported(tmp_path):
    assert main(["compare", str(DIAGRAMS / "irrational_crossing.yaml"), "--out", str(tmp_path)]) == 0
    hom = json.loads((tmp_path / "homotopy" / "metrics.json").read_text())
    base = json.loads((tmp_path / "baseline" / "metrics.json").read_text())
    assert hom["success"] and hom["collisions"] == 0
    assert [a["scripted"] for a in hom["agents"]] == [False, False, True]
    # The paper: the baseline fails here. Ours completes the run, but R3 gets closer to the
    # others than under the homotopy game (see the issue note for the figures).
    assert base["min_inter_agent_distance"] < hom["min_inter_agent_distance"]
    assert (tmp_path / "comparison.png").read_bytes()[:4] == b"\x89PNG"


def test_all_candidates_failing_does_not_crash(crossing):
    crossing.game.major_iterations_limit = 1
    crossing.game.iterations_limit = 1
    crossing.simulation.time_limit = 1.5
    result = simulate(crossing)
    m = compute_metrics(result)
    assert result.sim_time == 1.5
    assert m["solver_failures"] >= 10 and m["collisions"] == 0
    assert np.all(result.diagnostics["selected"] == -1)
