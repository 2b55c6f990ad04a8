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
