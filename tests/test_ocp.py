"""The baseline game OCP: what it plans is what the Simulator does (one unicycle model)."""

import numpy as np
import pytest
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import Demultiplexer, LogVectorOutput, TrajectorySource
from pydrake.trajectories import PiecewisePolynomial

from conftest import CROSSING
from drake_homogame.config import load_scenario_text
from drake_homogame.game.baseline import BaselineGame
from drake_homogame.game.ocp import potential
from drake_homogame.systems import UnicycleRobot


@pytest.fixture(scope="module")
def solved():
    scenario = load_scenario_text(CROSSING)
    # SNOPT with tight feasibility, so the dynamics residual it leaves is far below what we
    # check (SQP-RTI's plan is its QP's linearized states).
    scenario.game.solver = "snopt"
    scenario.game.major_feasibility_tolerance = 1e-7
    game = BaselineGame(scenario)
    x0 = np.array([a.start for a in scenario.agents])
    sol = game.solve(x0, None)
    assert sol.success
    return scenario, game, x0, sol


def test_planned_controls_through_the_simulator_match_the_predicted_states(solved):
    scenario, game, x0, sol = solved
    N, T, dt = scenario.num_agents, scenario.control.horizon, scenario.control.dt
    builder = DiagramBuilder()
    times = dt * np.arange(T + 1)
    u = np.concatenate([sol.commands.transpose(1, 0, 2).reshape(T, 2 * N),
                        sol.commands[:, -1].reshape(1, 2 * N)])
    source = builder.AddSystem(TrajectorySource(PiecewisePolynomial.ZeroOrderHold(times, u.T)))
    demux = builder.AddSystem(Demultiplexer([2] * N))
    builder.Connect(source.get_output_port(), demux.get_input_port())
    loggers = []
    for i in range(N):
        robot = builder.AddSystem(UnicycleRobot(x0[i]))
        builder.Connect(demux.get_output_port(i), robot.GetInputPort("command"))
        loggers.append(LogVectorOutput(robot.GetOutputPort("state"), builder, dt))
    diagram = builder.Build()
    simulator = Simulator(diagram)
    simulator.get_mutable_integrator().set_target_accuracy(1e-8)
    simulator.AdvanceTo(T * dt)
    context = simulator.get_context()
    for i, logger in enumerate(loggers):
        data = logger.FindLog(context).data().T
        np.testing.assert_allclose(data[:T + 1], sol.states[i], atol=2e-5)


def test_solution_satisfies_bounds_dynamics_and_separation(solved):
    scenario, game, x0, sol = solved
    lim = scenario.limits
    assert np.all(sol.commands[..., 0] >= lim.v_min - 1e-6) and np.all(sol.commands[..., 0] <= lim.v_max + 1e-6)
    assert np.all(np.abs(sol.commands[..., 1]) <= lim.omega_max + 1e-6)
    np.testing.assert_allclose(sol.states[:, 0], x0, atol=1e-9)
    for i in range(3):
        for j in range(i + 1, 3):
            d = np.linalg.norm(sol.states[i, 1:, :2] - sol.states[j, 1:, :2], axis=1)
            assert d.min() >= 1.0 - 1e-3


def test_reported_cost_is_the_potential(solved):
    scenario, game, x0, sol = solved
    refs = game.references(x0)
    assert sol.cost == pytest.approx(potential(sol.states, sol.commands, refs, scenario.weights), rel=1e-6)


def test_ipopt_is_selectable(crossing):
    scenario = crossing
    x0 = np.array([a.start for a in scenario.agents])
    scenario.game.solver = "ipopt"
    scenario.control.horizon = 15
    game = BaselineGame(scenario)
    sol = game.solve(x0, None)
    assert sol.solver == "ipopt" and sol.success


def test_separation_gain_is_what_a_unicycle_can_make_up():
    from drake_homogame.config import LimitsConfig
    from drake_homogame.game.ocp import separation_gain
    lim, dt, T = LimitsConfig(), 0.1, 40
    away = np.array([[1.0, 0.0]] * 3)
    gain = separation_gain(np.array([0.0, np.pi / 2, np.pi]), away, lim, dt, T)
    np.testing.assert_allclose(gain[0], lim.v_max * dt * np.arange(1, T + 1))  # facing away: top speed
    assert 0 < gain[1, 0] < 0.01 and gain[1, -1] < gain[0, -1]  # sideways: once turned
    turn = int(np.ceil(np.pi / 2 / (lim.omega_max * dt)))  # facing it, no reverse: not before 90 deg
    assert np.all(gain[2, :turn - 1] == 0) and gain[2, -1] > 0


def test_a_pair_under_the_margin_that_cannot_back_off_is_asked_to_hold_it():
    from drake_homogame.config import LimitsConfig
    from drake_homogame.game.ocp import coupling_margins, recovery_ramps
    lim, dt, T = LimitsConfig(), 0.1, 40
    x0 = np.array([[0.0, 0.0, 0.0], [0.95, 0.0, np.pi], [0.0, 3.0, 0.0]])  # R1, R2 head-on
    pairs = [(0, 1), (0, 2)]
    hold, far = coupling_margins(x0, pairs, 1.0, recovery_ramps("unicycle", lim, dt, T), T)
    turn = int(np.ceil(np.pi / 2 / (lim.omega_max * dt)))
    assert np.all(hold[:turn] <= 0.95) and np.all(hold >= 0.95 - 1e-3) and np.all(far == 1.0)
    before, _ = coupling_margins(x0, pairs, 1.0, recovery_ramps("top-speed", lim, dt, T), T)
    np.testing.assert_allclose(before, np.minimum(1.0, 0.95 - 0.02 + lim.v_max * dt * np.arange(1, T + 1)))
    # a robot between two, facing one with the other behind it, both facing it: every pair
    # holds (none is asked to separate by the middle one closing in on the other)
    line = np.array([[-0.9, 0.0, 0.0], [0.0, 0.0, np.pi], [0.9, 0.0, np.pi]])
    for margin in coupling_margins(line, [(0, 1), (0, 2), (1, 2)], 1.0, recovery_ramps("unicycle", lim, dt, T), T):
        assert np.all(margin[:turn] <= 0.9 + 1e-12) or np.all(margin == 1.0)


@pytest.mark.parametrize("other,other_path", [
    ([0.95, 0.0, np.pi], [[0.95, 0.0], [-3.0, 0.0]]),  # head-on, each facing the other
    ([0.95, 0.0, np.pi / 2], [[0.95, 0.0], [0.95, 0.001]]),  # R2 at its goal, facing across R1's way
])
def test_robots_held_under_the_margin_do_not_creep_closer_tick_after_tick(other, other_path):
    """R1 0.95 m from R2 and facing it, its reference through R2: 30 ticks of SNOPT's and
    SQP-RTI's first control, each tick from where the last left them, and they are never
    closer than at the start (to the solvers' tolerance): the margin that holds them is
    taken afresh each tick, so it must not let them give ground."""
    from drake_homogame.dynamics import unicycle_step
    from drake_homogame.game import make_ocp
    from drake_homogame.game.homotopy_game import candidate_references

    scenario = load_scenario_text(CROSSING)
    c = scenario.control
    for solver in ("snopt", "sqp-rti"):
        scenario.game.solver = solver
        ocp = make_ocp(2, c, scenario.limits, scenario.weights, scenario.game, coupling="distance")
        x = np.array([[0.0, 0.0, 0.0], other])
        guess = None
        for _ in range(30):
            refs = candidate_references(x, [np.array([[0.0, 0.0], [4.0, 0.0]]), np.array(other_path)], c)
            sol = ocp.solve(x, refs, *(guess or ocp.guess_from_references(x, refs)))
            u = sol.commands[:, 0] if sol.success else np.zeros((2, 2))
            guess = (sol.states, sol.commands) if sol.success else None
            x = unicycle_step(x, u, c.dt)
            assert np.hypot(*(x[0, :2] - x[1, :2])) >= 0.95 - 2e-3


def test_robots_under_the_margin_that_cannot_back_off_keep_a_feasible_game():
    """game.recovery_ramp unicycle: three robots each facing into another, the pairs at
    1.0001 / 0.9999 / 1.0 m (`homogame run --agents 3 --seed 16 --set game.solver=snopt` at
    t = 6.2 s, commit 46abb29): SNOPT solves the game and nobody gets closer; with
    ``top-speed`` every solve of that state failed (80 failed ticks in a row on that seed)."""
    from drake_homogame.scenarios import random_scenario
    x0 = np.array([[-0.2652, -0.1868, 0.1235], [-0.4804, 0.7899, -0.0328], [0.4729, 0.4878, -2.4162]])
    scenario = random_scenario(3, 16)
    scenario.game.solver = "snopt"
    pairs = [(0, 1), (0, 2), (1, 2)]
    solved = {}
    for ramp in ("unicycle", "top-speed"):
        scenario.game.recovery_ramp = ramp
        solved[ramp] = BaselineGame(scenario).solve(x0, None)
    assert not solved["top-speed"].success
    sol = solved["unicycle"]
    assert sol.success
    for i, j in pairs:
        start = np.linalg.norm(x0[i, :2] - x0[j, :2])
        assert np.linalg.norm(sol.states[i, 1:, :2] - sol.states[j, 1:, :2], axis=1).min() >= min(start, 1.0) - 2e-3
