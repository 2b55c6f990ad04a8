"""Agents we don't command (issue 16): predicted, not solved for; the walkers benchmark."""

import json
from pathlib import Path

import numpy as np
import pytest

from drake_homogame.cli import main
from drake_homogame.config import load_scenario, load_scenario_text
from drake_homogame.diagram import build_diagram, simulate
from drake_homogame.game import make_ocp
from drake_homogame.game.homotopy_game import candidate_references
from drake_homogame.metrics import compute_metrics, walker_contacts
from drake_homogame.prediction import VelocityEstimate, predict

# Two robots passing head-on; the walker H crosses their meeting point at 0.4 m/s, never
# yielding, timed to get there with them.
HEAD_ON_WITH_WALKER = """
agents:
  - {name: R1, start: [-3.0, 0.0, 0.0], goal: [3.0, 0.0]}
  - {name: R2, start: [3.0, 0.2, 3.1416], goal: [-3.0, 0.2]}
  - name: H
    start: [0.0, -2.4, 1.5708]
    goal: [0.0, 3.0]
    scripted: {waypoints: [[0.0, 3.0]], speed: 0.4, turn_rate: 2.0}
simulation: {time_limit: 25.0}
"""

# A person standing beside the robots' crossing (issue 16).
STANDING_PERSON = Path(__file__).resolve().parent.parent / "diagrams" / "person_standing_by_crossing.yaml"


def _robots_to_walker(result) -> float:
    d = np.linalg.norm(result.states[:, :2, :2] - result.states[:, 2:3, :2], axis=-1)
    return float(d.min())


@pytest.mark.parametrize("solver", ["sqp-rti", "snopt"])
def test_a_walker_crossing_in_front_of_two_robots_stays_clear_of_both(solver):
    scenario = load_scenario_text(HEAD_ON_WITH_WALKER)
    scenario.game.solver = solver
    if solver == "snopt":  # a few SNOPT solves a tick: keep the test short
        scenario.prefilter.top_k = 1
        scenario.simulation.time_limit = 14.0
    result = simulate(scenario)
    m = compute_metrics(result)
    assert _robots_to_walker(result) >= 0.7
    assert m["walker_collisions"] == 0 and m["collisions"] == 0
    if solver == "sqp-rti":
        assert m["success"]


def test_the_solve_leaves_a_predicted_agent_where_it_was_predicted():
    """A predicted agent is data of the OCP in both solver modes: not a decision variable,
    its positions unchanged, every player kept the growing margin away from them."""
    scenario = load_scenario_text(HEAD_ON_WITH_WALKER)
    c, T = scenario.control, scenario.control.horizon
    x = np.array([[-1.0, 0.0, 0.0], [1.0, 1.3, np.pi]])
    refs = candidate_references(x, [np.array([[-1.0, 0.0], [3.0, 0.0]]), np.array([[1.0, 1.3], [-3.0, 1.3]])], c)
    walker = predict(np.array([[0.0, -1.5]]), np.array([[0.0, 0.4]]), ["constant-velocity"], c.dt * np.arange(T + 1))
    margin = 1.0 + 0.1 * c.dt * np.arange(1, T + 1)
    for solver in ("sqp-rti", "snopt"):
        scenario.game.solver = solver
        ocp = make_ocp(2, c, scenario.limits, scenario.weights, scenario.game, coupling="distance",
                       obstacles=1, obstacle_margin=margin)
        given = walker.copy()
        sol = ocp.solve(x, refs, *ocp.guess_from_references(x, refs), obstacles=given)
        assert sol.success and sol.states.shape == (2, T + 1, 3)   # players only
        np.testing.assert_array_equal(given, walker)
        gap = np.linalg.norm(sol.states[:, 1:, :2] - walker[:, 1:], axis=-1)
        assert np.all(gap >= margin - 0.05)


def test_the_constant_velocity_prediction_of_a_walker_matches_its_motion():
    scenario = load_scenario_text(HEAD_ON_WITH_WALKER)
    scenario.simulation.time_limit = 6.0
    handles = build_diagram(scenario)
    result = simulate(scenario, handles)
    t = result.times
    k0 = int(np.searchsorted(t, 2.0))   # the walker, heading north at 0.4 m/s since the start
    estimate = VelocityEstimate(3, scenario.prediction.velocity_filter, scenario.prediction.max_speed)
    for k in range(k0 - 10, k0 + 1):
        v = estimate.update(result.states[k, :, :2], t[1] - t[0])
    np.testing.assert_allclose(v[2], [0.0, 0.4], atol=0.02)
    ahead = int(np.searchsorted(t, 4.0))
    predicted = predict(result.states[k0:k0 + 1, 2, :2], v[2:3], ["constant-velocity"], np.array([t[ahead] - t[k0]]))
    np.testing.assert_allclose(predicted[0, 0], result.states[ahead, 2, :2], atol=0.05)
    # the diagram's predictor holds the same estimate
    context = handles.diagram.CreateDefaultContext()
    assert handles.diagram.GetSubsystemByName("predictor").GetOutputPort("velocities").Eval(
        handles.diagram.GetSubsystemByName("predictor").GetMyContextFromRoot(context)).shape == (6,)


@pytest.mark.parametrize("solver", ["sqp-rti", "snopt"])
def test_a_person_standing_near_the_crossing_does_not_stop_the_robots(solver):
    scenario = load_scenario(STANDING_PERSON)
    scenario.game.solver = solver
    if solver == "snopt":   # a few SNOPT solves a tick: keep the test short (they arrive by ~22 s)
        scenario.prefilter.top_k = 2  # K = 1: the one class offered beside the person is infeasible
        scenario.simulation.time_limit = 26.0
    m = compute_metrics(simulate(scenario))
    assert m["success"], [a["reached"] for a in m["agents"]]
    assert m["walker_collisions"] == 0 and m["min_walker_distance"] >= 0.9


@pytest.mark.parametrize("nearest", [False, True])
def test_four_robots_jammed_round_a_person_standing_in_the_crossing_get_out(nearest):
    """The walkers benchmark's seed 5: a person stands in the middle of four robots' crossing.
    With every new class started from its references (``homotopy.nearest_warm_start``
    false) they jam round it from t ~ 6 s and every candidate is infeasible. Braking (the
    paper preset's fallback) leaves the jam standing to the time limit (335 failed ticks);
    with NH-ORCA's step as the fallback they get apart and all four are home by ~24 s.
    Started from the nearest class's plan, they do not jam."""
    from drake_homogame.scenarios import walker_scenario

    scenario = walker_scenario(5)
    assert scenario.num_agents == 5 and scenario.agents[4].scripted is not None
    assert scenario.game.fallback == "nh-orca"
    scenario.homotopy.nearest_warm_start = nearest
    scenario.simulation.time_limit = 28.0
    m = compute_metrics(simulate(scenario))
    assert m["success"]
    assert (m["solver_failures"] == 0) if nearest else (m["solver_failures"] > 0)  # the jam, and left
    assert m["collisions"] == 0 and m["walker_collisions"] == 0


def test_a_robot_whose_straight_line_runs_through_a_person_standing_goes_round_them():
    """The walkers benchmark's seed 47: after letting R2 by, R1's straight line to its goal
    runs through a person standing 1.2 m away. Scored as free flow past the horizon, the free
    candidate (turn in place and wait) won over the class round the person every other
    deadlock-watch period, and R1 turned to and fro in place until 29 s; with the straight
    line's wait for the person counted (``conflict_delay``) it goes round and is home by ~19 s."""
    from drake_homogame.scenarios import walker_scenario

    scenario = walker_scenario(47)
    assert scenario.agents[-1].scripted is not None and scenario.num_agents == 3
    scenario.simulation.time_limit = 22.0
    m = compute_metrics(simulate(scenario))
    assert m["success"], [a["completion_time"] for a in m["agents"]]
    assert m["walker_collisions"] == 0 and m["collisions"] == 0


def test_a_walker_walking_into_a_standing_robot_is_not_the_robots_collision():
    dt = 0.1
    times = dt * np.arange(30)
    states = np.zeros((30, 2, 3))
    states[:, 1, 0] = 3.0 - 1.0 * times          # the walker walks into robot 0, which stands
    m = walker_contacts(times, states, [True, False], 0.35)
    assert m["walker_collisions"] == 1 and m["robot_caused_collisions"] == 0
    states[:, 0, 0] = 0.1 * times                # now the robot drives towards it too
    m = walker_contacts(times, states, [True, False], 0.35)
    assert m["walker_collisions"] == 1 and m["robot_caused_collisions"] == 1


def test_walkers_benchmark_writes_its_table(tmp_path):
    assert main(["benchmark", "walkers", "--trials", "2", "--workers", "2", "--time-limit", "1.5",
                 "--out", str(tmp_path)]) == 0
    md = (tmp_path / "walkers.md").read_text()
    for label in ("| homotopy |", "| homotopy, walker a player (paper) |", "| baseline |", "| nh-orca |"):
        assert label in md
    data = json.loads((tmp_path / "walkers.json").read_text())
    assert data["summary"]["homotopy"]["runs"] == 2
    assert "crossing" in data["summary"]["homotopy"]["per_kind"]
