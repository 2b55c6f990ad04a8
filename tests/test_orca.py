"""NH-ORCA: the holonomic core against RVO2 (pyrvo), the allowed polygon, closed loop."""

import json

import numpy as np
import pytest

from drake_homogame.cli import main
from drake_homogame.config import LimitsConfig, OrcaConfig, load_scenario_text
from drake_homogame.diagram import simulate
from drake_homogame.metrics import compute_metrics
from drake_homogame.orca.nh_orca import allowed_polygon, nh_orca_commands, tracking_error
from drake_homogame.orca.orca import neighbors_of, orca_lines, orca_velocity

pyrvo = pytest.importorskip("pyrvo")


def _max_violation(lines, v):
    return max(d[0] * (p[1] - v[1]) - d[1] * (p[0] - v[0]) for p, d in lines)


def test_holonomic_core_agrees_with_rvo2():
    rng = np.random.default_rng(0)
    radius, tau, vmax, dt = 0.5, 3.0, 0.55, 0.1
    feasible_cases = infeasible_cases = velocity_mismatch = 0
    for trial in range(300):
        n = int(rng.integers(2, 9))
        spread = rng.choice([1.5, 3.0, 6.0])  # 1.5: crowded, most cases infeasible
        pos = rng.uniform(-spread, spread, (n, 2))
        vel = rng.uniform(-0.6, 0.6, (n, 2))
        pref = rng.uniform(-0.6, 0.6, (n, 2))
        sim = pyrvo.RVOSimulator(dt, 100.0, 20, tau, tau, radius, vmax, pyrvo.Vector2(0, 0))
        for k in range(n):
            a = sim.add_agent(tuple(pos[k]))
            sim.set_agent_velocity(a, tuple(vel[k]))
            sim.set_agent_pref_velocity(a, tuple(pref[k]))
        sim.do_step()
        for k in range(n):
            ref = np.array(sim.get_agent_velocity(k).to_tuple())
            mine, feasible = orca_velocity(k, pos, vel, np.full(n, radius), pref, vmax, tau, dt, 100.0, 20)
            if feasible:
                feasible_cases += 1
                np.testing.assert_allclose(mine, ref, atol=1e-4)
                continue
            infeasible_cases += 1
            # RVO2's fallback minimizes the largest violation; where that minimum is not
            # unique, single- versus double-precision rounding can pick another point of it.
            nb = neighbors_of(k, pos, 100.0, 20)
            lines = orca_lines(tuple(pos[k]), tuple(vel[k]), radius,
                               [(tuple(pos[j]), tuple(vel[j]), radius) for j in nb], tau, dt)
            assert _max_violation(lines, mine) == pytest.approx(_max_violation(lines, ref), abs=1e-3)
            velocity_mismatch += bool(np.abs(mine - ref).max() > 1e-4)
    assert feasible_cases > 300 and infeasible_cases > 300
    assert velocity_mismatch <= 0.02 * infeasible_cases


def test_velocities_lie_in_the_allowed_polygon_and_commands_in_the_bounds():
    config, limits, dt = OrcaConfig(), LimitsConfig(), 0.1
    polygon = allowed_polygon(config, limits, dt)
    # The polygon's vertices are tracked within E (it lies inside the allowed set).
    V = polygon.vertices
    err = tracking_error(np.arctan2(V[:, 1], V[:, 0]), np.hypot(V[:, 0], V[:, 1]), config.tracking_time, limits, dt)
    assert err.max() <= config.tracking_error + 1e-9
    rng = np.random.default_rng(1)
    for _ in range(100):
        n = int(rng.integers(2, 7))
        states = np.column_stack([rng.uniform(-2.5, 2.5, (n, 2)), rng.uniform(-np.pi, np.pi, n)])
        velocities = rng.uniform(-0.3, 0.3, (n, 2))
        goals = rng.uniform(-4, 4, (n, 2))
        hol, cmd, _ = nh_orca_commands(states, velocities, goals, config, limits, dt, rng)
        for i in range(n):
            c, s = np.cos(-states[i, 2]), np.sin(-states[i, 2])
            local = np.array([c * hol[i, 0] - s * hol[i, 1], s * hol[i, 0] + c * hol[i, 1]])
            assert polygon.contains(local, tol=1e-7)
        assert np.all(cmd[:, 0] >= limits.v_min) and np.all(cmd[:, 0] <= limits.v_max)
        assert np.all(cmd[:, 1] >= limits.omega_min) and np.all(cmd[:, 1] <= limits.omega_max)


SWAP = """
agents:
  - {name: A, start: [-3.0, 0.05, 0.0], goal: [3.0, 0.0]}
  - {name: B, start: [3.0, -0.05, 3.14159], goal: [-3.0, 0.0]}
controller: nh-orca
"""


def test_head_on_swap_reaches_goals_without_collision():
    scenario = load_scenario_text(SWAP)
    m = compute_metrics(simulate(scenario))
    bound = 2 * (scenario.orca.radius + scenario.orca.tracking_error) - scenario.orca.tracking_error
    assert m["success"] and m["collisions"] == 0
    assert m["min_inter_agent_distance"] >= bound


def test_default_scenario_with_nh_orca_from_the_cli(tmp_path):
    assert main(["run", "--controller", "nh-orca", "--out", str(tmp_path)]) == 0
    m = json.loads((tmp_path / "metrics.json").read_text())
    assert m["controller"] == "nh-orca"
    assert m["success"] and m["collisions"] == 0
    assert m["min_inter_agent_distance"] >= 0.95
    for key in ("solver_failures", "sim_time", "mean_inter_agent_distance", "agents", "step_time_ms"):
        assert key in m
    assert {"orca", "total"} <= set(m["step_time_ms"])


def test_roundabout_velocities_circulate_counter_clockwise_toward_the_lane():
    """A circulating agent keeps the centre on its left at the given speed, steered toward
    the lane's radius; the others keep their preferred velocities."""
    from drake_homogame.orca.nh_orca import roundabout_velocities

    positions = np.array([[2.0, 0.0], [0.0, 1.0], [0.0, -3.0], [5.0, 5.0]])
    preferred = np.array([[9.0, 9.0], [9.0, 9.0], [9.0, 9.0], [-0.3, 0.1]])
    v = roundabout_velocities(positions, np.zeros(2), np.array([True, True, True, False]), 0.5, 2.0, preferred)
    np.testing.assert_allclose(v[0], [0.0, 0.5], atol=1e-12)  # on the lane: the tangent, counter-clockwise
    np.testing.assert_allclose(np.hypot(v[:3, 0], v[:3, 1]), 0.5)
    cross = positions[:3, 0] * v[:3, 1] - positions[:3, 1] * v[:3, 0]
    assert np.all(cross > 0)  # counter-clockwise round the centre
    radial = np.einsum("ij,ij->i", positions[:3], v[:3])
    assert radial[1] > 0 and radial[2] < 0  # inside the lane: outward; outside: inward
    np.testing.assert_array_equal(v[3], preferred[3])
