"""A solver that fails never crashes a run: the MPC falls back and counts the failure."""

import numpy as np

from drake_homogame.diagram import simulate
from drake_homogame.metrics import compute_metrics
from drake_homogame.plotting import animate_trajectories


def test_forced_solver_failures_are_counted_and_the_run_completes(crossing, tmp_path):
    crossing.game.major_iterations_limit = 1
    crossing.game.iterations_limit = 1
    crossing.simulation.time_limit = 2.0
    result = simulate(crossing)
    m = compute_metrics(result)
    assert result.sim_time == 2.0
    assert m["solver_failures"] >= 15
    assert m["collisions"] == 0
    assert np.all(result.diagnostics["solved"] == 0)
    # Fallback is braking when no plan was ever found: robots stay at their starts.
    np.testing.assert_allclose(result.states[-1, :, :2], result.states[0, :, :2], atol=1e-9)
    gif = animate_trajectories(result, tmp_path / "run.gif", max_frames=5)
    assert gif.read_bytes()[:6] == b"GIF89a"
