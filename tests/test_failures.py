"""A solver that fails never crashes a run: the MPC falls back and counts the failure."""

import numpy as np
import pytest

from drake_homogame.diagram import simulate
from drake_homogame.metrics import compute_metrics
from drake_homogame.plotting import animate_trajectories


@pytest.mark.parametrize("fallback", ["nh-orca", "brake"])
def test_forced_solver_failures_are_counted_and_the_run_completes(crossing, tmp_path, fallback):
    crossing.game.solver = "snopt"
    crossing.game.major_iterations_limit = 1
    crossing.game.iterations_limit = 1
    crossing.game.fallback = fallback
    crossing.simulation.time_limit = 2.0
    result = simulate(crossing)
    m = compute_metrics(result)
    assert result.sim_time == 2.0
    assert m["solver_failures"] >= 15
    assert m["collisions"] == 0
    assert np.all(result.diagnostics["solved"] == 0)
    start, end = result.states[0, :, :2], result.states[-1, :, :2]
    goals = np.array([a.goal for a in crossing.agents])
    if fallback == "brake":  # no plan was ever found: the robots stay at their starts
        np.testing.assert_allclose(end, start, atol=1e-9)
    else:  # NH-ORCA's step drives them towards their goals meanwhile
        assert np.all(np.linalg.norm(goals - end, axis=1) < np.linalg.norm(goals - start, axis=1) - 0.3)
    gif = animate_trajectories(result, tmp_path / "run.gif", max_frames=5)
    assert gif.read_bytes()[:6] == b"GIF89a"


def _head_on_plan(T: int, speed: float):
    """Two robots 4 m apart on the x axis, planned to drive toward each other at ``speed``."""
    from drake_homogame.game.mpc import PlanMemory

    commands = np.zeros((2, T, 2))
    commands[:, :, 0] = speed
    states = np.zeros((2, T + 1, 3))   # only the commands are replayed
    return PlanMemory(True, 0, states, commands)


def test_a_failed_tick_replays_the_previous_plan_only_while_it_keeps_the_robots_apart(crossing):
    """mpc.fallback_tick: the previous plan's next control while the rest of it, rolled out
    from the current states, keeps the driven robots apart; a plan that would drive them into
    each other is not replayed: they brake."""
    from drake_homogame.game.mpc import fallback_tick

    limits, dt, T = crossing.limits, 0.1, 40
    x = np.array([[-2.0, 0.0, 0.0], [2.0, 0.0, np.pi]])
    slow = fallback_tick(_head_on_plan(T, 0.1), limits, None, x, dt, 1.0, 0.1)   # 3.2 m apart at the end
    assert slow.fallback == "previous-plan" and slow.command[0, 0] == 0.1
    fast = fallback_tick(_head_on_plan(T, 0.5), limits, None, x, dt, 1.0, 0.1)   # 0.1 m apart at the end
    assert fast.fallback == "brake" and np.all(fast.command == 0.0)
    assert not fast.memory.valid   # nothing left to replay at the next failed tick
    # A scripted robot's part of the plan is only the game's guess: braking for it would leave
    # the driven robot standing in its way.
    other = fallback_tick(_head_on_plan(T, 0.5), limits, None, x, dt, 1.0, 0.1, driven=[True, False])
    assert other.fallback == "previous-plan"


def test_the_fallback_escape_drives_a_threatened_robot_away_from_a_walker(crossing):
    """mpc.clearance_escape: NH-ORCA's step turns the robot in place (v = 0) while a walker
    ahead-left walks at it (standing, 0.1 m in 2 s). The escape instead picks the held
    command that keeps the walker farthest away, and it keeps more than standing would. With
    no walker coming, NH-ORCA's command stands."""
    from drake_homogame.dynamics import rollout
    from drake_homogame.game.mpc import ESCAPE_HORIZON, clearance_escape

    limits, dt = crossing.limits, 0.1
    robot, turn = np.array([0.0, 0.0, 0.0]), np.array([0.0, 0.5])
    walker, walking = np.array([[0.5, 0.8]]), np.array([[-0.2, -0.35]])
    u = clearance_escape(robot, turn, walker, walking, np.array([True]), limits, dt, 1.0)
    steps = int(round(ESCAPE_HORIZON / dt))
    t = dt * np.arange(steps + 1)
    path = rollout(robot, np.tile(u, (steps, 1)), dt)[:, :2]
    future = walker[0] + walking[0] * t[:, None]
    assert u[0] > 0.0
    assert np.linalg.norm(path - future, axis=1).min() > np.linalg.norm(future - robot[:2], axis=1).min() + 0.3
    away = np.array([[0.5, 2.5]])  # 2.6 m off, walking at 0.4 m/s: no threat within the horizon
    assert np.array_equal(clearance_escape(robot, turn, away, walking, np.array([True]), limits, dt, 1.0), turn)
