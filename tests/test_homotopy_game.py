"""The homotopy-guided potential game: the OCP, candidates, switching penalty, closed loop."""

import json

import numpy as np
import pytest

from drake_homogame.cli import main
from drake_homogame.config import apply_overrides, load_scenario, preset_assignments
from drake_homogame.diagram import simulate
from drake_homogame.dynamics import rollout
from drake_homogame.game.homotopy_game import HomotopyGame
from drake_homogame.game.ocp import agent_cost, homotopy_constraint_values, potential
from drake_homogame.homotopy import homotopy_plan, winding_codes
from drake_homogame.metrics import compute_metrics
from drake_homogame.references import path_progress, points_at_arc_length, arc_lengths, time_indexed_reference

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
    crossing.game.solver = "snopt"  # converged, to the constraints' accuracy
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


def paper(scenario):
    return apply_overrides(scenario, preset_assignments(DIAGRAMS / "presets" / "paper.yaml"))


@pytest.fixture(scope="module")
def first_nine_seconds():
    """The representative crossing's first 9 s (the crossing itself) in the paper's
    configuration, lambda_pen 0 and 100."""
    results = {}
    for lam in (0.0, 100.0):
        scenario = paper(load_scenario(DIAGRAMS / "three_robot_crossing.yaml"))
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


def test_the_selected_candidate_has_the_lowest_arrival_score_and_the_free_candidate_competes():
    """Our configuration: the score is the summed estimated arrival time plus lambda_time per
    switch; the free candidate (slot K) is one of them, and leaving it (or going to it)
    costs lambda_time."""
    scenario = load_scenario(DIAGRAMS / "three_robot_crossing.yaml")
    scenario.simulation.time_limit = 6.0
    d = simulate(scenario).diagnostics
    K = scenario.prefilter.top_k
    costs = np.stack([d[f"cost_{k}"] for k in range(K + 1)], axis=1)
    penalties = np.stack([d[f"penalty_{k}"] for k in range(K + 1)], axis=1)
    solved = np.flatnonzero(d["solved"] > 0.5)
    assert len(solved) == len(d["solved"])
    for t in solved:
        sel = int(d["selected"][t])
        assert costs[t, sel] == np.min(costs[t])
        assert costs[t, sel] < 20.0 * scenario.num_agents  # summed arrival times [s], not Phi_h
    lam = scenario.homotopy.lambda_time
    for t in solved[1:]:
        if int(d["selected"][t]) != int(d["selected"][t - 1]) and K in (int(d["selected"][t]), int(d["selected"][t - 1])):
            assert penalties[t, int(d["selected"][t])] >= lam  # a switch from or to the free candidate paid


def test_switching_penalty_reduces_class_switches(first_nine_seconds):
    switches = {lam: int(r.diagnostics["class_switches"][-1]) for lam, r in first_nine_seconds.items()}
    assert switches[0.0] >= switches[100.0]


def test_irrational_agent_homotopy_succeeds_and_baseline_is_reported(tmp_path):
    assert main(["compare", str(DIAGRAMS / "irrational_crossing.yaml"), "--out", str(tmp_path)]) == 0
    ours = {c: json.loads((tmp_path / c / "metrics.json").read_text()) for c in ("homotopy", "baseline")}
    assert [a["scripted"] for a in ours["homotopy"]["agents"]] == [False, False, True]
    # R3 predicted (constant velocity), not a player: both games keep their distance from it.
    for m in ours.values():
        assert m["success"] and m["collisions"] == 0 and m["min_walker_distance"] >= 0.95
    assert (tmp_path / "comparison.png").read_bytes()[:4] == b"\x89PNG"
    # The paper's configuration (R3 a player of the game, which has it yield): both games
    # plan to pass closer to it than when it is predicted.
    assert main(["compare", str(DIAGRAMS / "irrational_crossing.yaml"), "--preset", "paper",
                 "--out", str(tmp_path / "paper")]) == 0
    for c, m in ours.items():
        paper = json.loads((tmp_path / "paper" / c / "metrics.json").read_text())
        assert paper["min_walker_distance"] < m["min_walker_distance"]


def test_all_candidates_failing_does_not_crash(crossing):
    crossing.game.solver = "snopt"
    crossing.game.major_iterations_limit = 1
    crossing.game.iterations_limit = 1
    crossing.simulation.time_limit = 1.5
    result = simulate(crossing)
    m = compute_metrics(result)
    assert result.sim_time == 1.5
    assert m["solver_failures"] >= 10 and m["collisions"] == 0
    assert np.all(result.diagnostics["selected"] == -1)


class _FailsWhenWarm:
    """A stand-in OCP: a solve from a warm start fails, one from the references succeeds."""

    def __init__(self, ocp):
        self.ocp, self.calls = ocp, []
        self.distance_variant = self

    def guess_from_references(self, x, refs):
        return self.ocp.guess_from_references(x, refs)

    def solve(self, x, refs, X0, U0, *steps, **kw):
        from drake_homogame.game.ocp import OcpSolution

        cold = np.allclose(X0, self.ocp.guess_from_references(x, refs)[0])
        self.calls.append("references" if cold else "warm")
        return OcpSolution(cold, 0 if cold else -2, 1.0 if cold else np.inf, X0, U0, 0.001, "stub")


class _AlwaysFails(_FailsWhenWarm):
    """The same stand-in, failing from the references too."""

    def solve(self, x, refs, X0, U0, *steps, **kw):
        import dataclasses

        return dataclasses.replace(super().solve(x, refs, X0, U0, *steps, **kw), success=False, cost=np.inf)


def test_a_failed_homotopy_candidate_is_retried_from_its_references_like_the_baseline(crossing):
    """When every warm-started solve fails, the homotopy game solves each of those candidates
    again from its references before it falls back: what the baseline game does with its
    single solve. (Selection by Phi_h, so that no candidate is skipped at the first tick and
    each has a warm start at the second.)"""
    from drake_homogame.game.baseline import BaselineGame
    from drake_homogame.game.mpc import PlanMemory

    x, goals = _mid_crossing(crossing, 0.2)
    c = crossing.control
    plan = homotopy_plan(x[:, :2], goals, crossing.planner, crossing.prefilter, c.v_ref * c.dt, c.dt)
    game = HomotopyGame(apply_overrides(crossing, ["homotopy.selection=potential"]))
    _, memory, diag = game.step(x, game.initial_memory(), plan)   # real solves: the warm starts
    warm = int(np.sum(np.isfinite([diag[f"cost_{k}"] for k in range(game.slots)])))
    assert warm >= 2
    stub = _FailsWhenWarm(game.ocp)
    game.solver.ocp = stub
    _, _, diag = game.step(x, memory, plan)
    assert stub.calls == ["warm"] * warm + ["references"] * warm
    assert diag["solved"] == 1.0 and diag["failures"] == 0.0
    X0, U0 = game.ocp.guess_from_references(x, game.references(x, plan.top[0]))

    baseline = BaselineGame(crossing)
    base_stub = _FailsWhenWarm(baseline.ocp)
    baseline.ocp = base_stub
    memory = PlanMemory(True, 0, X0 + 0.3, U0)
    command, _, diag = baseline.step(x, baseline._packer.pack(**memory.as_arrays()))
    assert base_stub.calls == ["warm", "references"] and diag["solved"] == 1.0


@pytest.mark.parametrize("nearest", [True, False])
def test_a_class_without_a_plan_of_its_own_starts_from_the_nearest_classs_plan(crossing, nearest):
    """A candidate whose joint class had no plan at the last tick is warm-started from the
    plan of the class nearest to it (fewest pairs passing the other way), and solved from its
    references only if that fails (``homotopy.nearest_warm_start``; without it, from its
    references at once). At N = 12 the classes change nearly every tick, and cold plans
    that start slowly kept the robots crawling."""
    x, goals = _mid_crossing(crossing, 0.2)
    c = crossing.control
    plan = homotopy_plan(x[:, :2], goals, crossing.planner, crossing.prefilter, c.v_ref * c.dt, c.dt)
    game = HomotopyGame(apply_overrides(crossing, ["homotopy.selection=potential",
                                                   f"homotopy.nearest_warm_start={str(nearest).lower()}"]))
    _, memory, _ = game.step(x, game.initial_memory(), plan)   # real solves: the plans
    m = game._packer.unpack(memory)
    classes = m["cache_class"][:game.K]
    valid = m["cache_valid"][:game.K] > 0.5
    assert valid.any()
    for k in np.flatnonzero(valid):  # every class moved by one pair: no plan of its own
        i, j = np.argwhere(classes[k] != 2)[0]
        classes[k, i, j] = 1 - classes[k, i, j]
    stub = _AlwaysFails(game.ocp)  # so that none is skipped for another's score
    game.solver.ocp = stub
    game.step(x, game._packer.pack(**m), plan)
    homotopy = len(list(plan.top)[:game.K])
    expected = ["warm", "references"] * homotopy if nearest else ["references"] * homotopy
    assert stub.calls[:1 + len(expected)] == ["warm"] + expected  # the free candidate's own first


class _AlwaysFailsSteps(_AlwaysFails):
    """``_AlwaysFails``, logging each solve's start and QP steps: ("warm", (3,)), ..."""

    def solve(self, x, refs, X0, U0, *steps, **kw):
        solution = super().solve(x, refs, X0, U0, *steps, **kw)
        self.calls[-1] = (self.calls[-1], steps)
        return solution


def test_a_class_that_leaves_out_a_pair_is_the_same_class_and_continues_its_failed_iterate(crossing):
    """Local classes: last tick's class without an entry for a pair this tick's has (an agent
    that was outside the neighbourhood) is the same class (``same_class``). Its failed
    iterate is the candidate's own: it continues for ``game.rti_retry_steps`` QP steps, not
    solved as another class's plan (all the steps, then again from the references)."""
    from drake_homogame.homotopy.signatures import ABSENT

    x, goals = _mid_crossing(crossing, 0.2)
    c = crossing.control
    plan = homotopy_plan(x[:, :2], goals, crossing.planner, crossing.prefilter, c.v_ref * c.dt, c.dt)
    game = HomotopyGame(apply_overrides(crossing, ["homotopy.selection=potential"]))
    _, memory, _ = game.step(x, game.initial_memory(), plan)   # real solves: the plans
    m = game._packer.unpack(memory)
    valid = np.flatnonzero(m["cache_valid"][:game.K] > 0.5)
    homotopy = len(list(plan.top)[:game.K])
    assert valid.size == homotopy and game.retry_steps > 0  # every class has a plan of its own
    for k in valid:  # the last tick's classes leave a pair out, and failed
        m["cache_class"][k, 0, 0] = ABSENT
        m["cache_failed"][k] = 1.0
    stub = _AlwaysFailsSteps(game.ocp)
    game.solver.ocp = stub
    game.step(x, game._packer.pack(**m), plan)
    assert stub.calls[1:1 + homotopy] == [("warm", (game.retry_steps,))] * homotopy  # the free one's first


@pytest.mark.parametrize("robots", [3, 6])
def test_a_candidate_left_unsolved_could_not_have_won(crossing, robots):
    """Our selection solves the free candidate first and skips a Pi_top candidate whose
    penalty plus arrival bound along its own paths is at least the best score: solved alone,
    every skipped candidate scores no better than the one applied, also with six robots,
    where the crossings past the horizon count in the score (``conflict_delay``)."""
    from drake_homogame.config import load_scenario_text
    from drake_homogame.game.homotopy_game import (INTRUSION_SECONDS, SKIPPED, arrival_times,
                                                   conflict_delay, solve_candidate)

    if robots > 3:  # six on a ring, bound for the opposite side: their straight lines meet
        crossing = load_scenario_text(_ring(robots, 3.0, 30.0))
    c, checked = crossing.control, 0
    for fraction in ((0.0, 0.2, 0.25, 0.28, 0.3) if robots == 3 else (0.1, 0.2)):
        x, goals = _mid_crossing(crossing, fraction)
        plan = homotopy_plan(x[:, :2], goals, crossing.planner, crossing.prefilter, c.v_ref * c.dt, c.dt)
        game = HomotopyGame(crossing)
        _, _, diag = game.step(x, game.initial_memory(), plan)
        assert diag["solved"] == 1.0
        best = min(diag[f"cost_{k}"] for k in range(game.slots))
        for k in range(len(plan.top[:game.K])):
            if diag[f"status_{k}"] != SKIPPED:
                continue
            paths = [p.points for p in plan.top[k].paths]
            sol = solve_candidate(game.ocp, c, x, paths, None, ())
            if sol.success:
                checked += 1
                score = (np.sum(arrival_times(sol.states, paths, game.goals, c,
                                              crossing.simulation.goal_tolerance))
                         + diag[f"penalty_{k}"] + INTRUSION_SECONDS * sol.intrusion
                         + conflict_delay(sol.states, paths, c, game.separation,
                                          crossing.homotopy.conflict_min))
                assert score >= best
    assert checked >= 1  # the rule did skip a candidate that can be solved


def _along(points, control, steps):
    """A plan (steps + 1, 3) that follows a path (points) at v_ref from its start."""
    refs = time_indexed_reference(points, points[0], control.v_ref, control.dt, steps)
    return np.column_stack([refs, np.zeros(len(refs))])


def test_straight_lines_crossing_past_the_horizon_cost_the_wait_a_rotary_does_not(crossing):
    """homotopy.conflict_delay: six robots heading for the opposite side of a circle. Their
    plans keep apart within the horizon, but on straight lines all six are in the middle
    together past it: each of the 15 pairs costs margin / v_ref. Passing round the middle
    the same way, on a circle, they never come within the margin: no delay. Crossings that
    link fewer than ``conflict_min`` robots are the game's: none either."""
    from drake_homogame.game.homotopy_game import conflict_delay

    c, T, margin, group = crossing.control, crossing.control.horizon, 1.0, crossing.homotopy.conflict_min
    assert 3 <= group <= 6
    angles = np.radians(np.arange(6) * 60.0)
    unit = np.column_stack([np.cos(angles), np.sin(angles)])
    starts, goals = 6.0 * unit, -6.0 * unit
    straight = [np.array([s, g]) for s, g in zip(starts, goals)]
    arc = np.linspace(0.0, np.pi, 30)
    rotary = [np.vstack([s, 3.0 * np.column_stack([np.cos(a + arc), np.sin(a + arc)]), g])
              for s, g, a in zip(starts, goals, angles)]

    def delay(paths, min_group=group):
        return conflict_delay(np.stack([_along(p, c, T) for p in paths]), paths, c, margin, min_group)

    assert delay(straight) == pytest.approx(15 * margin / c.v_ref, rel=0.05)
    assert delay(rotary) == 0.0
    few = straight[:group - 1]  # fewer robots than conflict_min: the game's
    assert delay(few) == 0.0
    pairs = len(few) * (len(few) - 1) / 2
    assert delay(few, min_group=2) == pytest.approx(pairs * margin / c.v_ref, rel=0.05)
    late = [straight[0], np.array([[0.0, 12.0], [0.0, -6.0]])]  # the middle 18 s after the first
    assert delay(late, min_group=2) == 0.0


def test_a_straight_line_through_a_person_standing_on_it_past_the_horizon_costs_the_wait(crossing):
    """conflict_delay with predicted agents: one robot (fewer than conflict_min: no crossing
    of robots counts) whose straight line to its goal runs, past the horizon, through a
    person standing on it loses margin / v_ref; the path of a class round the person, at the
    margin, loses nothing, and neither does a person gone from the line when it gets there."""
    from drake_homogame.game.homotopy_game import conflict_delay, continuation_times
    from drake_homogame.prediction import predict

    c, T, margin = crossing.control, crossing.control.horizon, 1.0
    times = continuation_times(c)
    straight = [np.array([[-6.0, 0.0], [6.0, 0.0]])]
    arc = np.linspace(np.pi, 0.0, 40)
    around = [np.vstack([[-6.0, 0.0], 1.1 * np.column_stack([np.cos(arc), np.sin(arc)]), [6.0, 0.0]])]
    standing = predict(np.zeros((1, 2)), np.zeros((1, 2)), ["stationary"], times)
    walking_off = predict(np.zeros((1, 2)), np.array([[0.0, 0.5]]), ["constant-velocity"], times)

    def delay(paths, person):
        plan = np.stack([_along(p, c, T) for p in paths])
        return conflict_delay(plan, paths, c, margin, crossing.homotopy.conflict_min, person)

    assert delay(straight, None) == 0.0
    assert delay(straight, standing) == pytest.approx(margin / c.v_ref, rel=0.05)
    assert delay(around, standing) == 0.0
    assert delay(straight, walking_off) == 0.0


class _FailsUnlessFree:
    """A stand-in OCP: every homotopy candidate's solve fails; its ``distance_variant`` (the
    free candidate's) is the real one."""

    def __init__(self, ocp):
        self.ocp, self.distance_variant, self.calls = ocp, ocp.distance_variant, 0

    def guess_from_references(self, x, refs):
        return self.ocp.guess_from_references(x, refs)

    def solve(self, x, refs, X0, U0, *steps, **kw):
        from drake_homogame.game.ocp import OcpSolution

        self.calls += 1
        return OcpSolution(False, -2, np.inf, X0, U0, 0.001, "stub")


def test_a_free_plan_that_stands_short_of_the_goals_is_a_jam(crossing):
    game = HomotopyGame(crossing)
    x, _ = _mid_crossing(crossing, 0.1)
    T, dt, v = crossing.control.horizon, crossing.control.dt, crossing.control.v_ref
    standing = np.repeat(x[:, None, :], T + 1, axis=1)
    assert game._jammed(standing, x)
    moving = standing.copy()
    heading = (game.goals - x[:, :2]) / np.linalg.norm(game.goals - x[:, :2], axis=1)[:, None]
    moving[:, :, :2] += heading[:, None, :] * v * dt * np.arange(T + 1)[None, :, None]
    assert not game._jammed(moving, x)


@pytest.mark.parametrize("fallback,jam", [("brake", True), ("nh-orca", False), ("nh-orca", True)])
def test_the_deadlock_watch_gives_the_free_candidate_back_when_no_class_is_feasible(crossing, fallback, jam):
    """The deadlock watch keeps the free candidate (the baseline's tick) out for stall_time so
    a homotopy class can break a jam; if no class is feasible the tick is the free
    candidate's, unless its plan is the jam itself (``_jammed``) and game.fallback is nh-orca:
    then NH-ORCA's step gets the robots moving. Ticks not under the free candidate do not
    count towards a new stall (before, the free candidate could stay out for good while every
    class failed)."""
    from drake_homogame.game.mpc import escape_commands

    crossing.game.fallback = fallback
    x, goals = _mid_crossing(crossing, 0.1)
    c = crossing.control
    plan = homotopy_plan(x[:, :2], goals, crossing.planner, crossing.prefilter, c.v_ref * c.dt, c.dt)
    game = HomotopyGame(crossing)
    game._jammed = lambda states, x, caught=None: jam
    _, memory, _ = game.step(x, game.initial_memory(), plan)
    m = game._packer.unpack(memory)
    m.update(free_blocked=[crossing.homotopy.stall_time], free_applied=[0.0],
             stalled_for=np.full(game.num_players, crossing.homotopy.stall_time))
    stub = _FailsUnlessFree(game.ocp)
    game.solver.ocp = stub
    command, memory, diag = game.step(x, game._packer.pack(**m), plan)
    assert stub.calls >= 1  # the classes were tried
    if fallback == "brake" or not jam:
        assert diag["solved"] == 1.0 and diag["failures"] == 0.0 and diag["selected"] == game.K
    else:
        assert diag["solved"] == 0.0 and diag["failures"] == 1.0
        escape = escape_commands(crossing, x, None, game.roles.players)
        np.testing.assert_allclose(command, escape)
        assert np.all(escape[:, 0] > 0.05)  # moving, not braking
    m = game._packer.unpack(memory)
    assert m["free_blocked"][0] > 0 and m["free_applied"][0] == 0.0  # still out, and not counting
    # while out, standing still does not add up: the free candidate comes back after stall_time
    for _ in range(int(round(crossing.homotopy.stall_time / c.dt)) + 1):
        _, memory, diag = game.step(x, memory, plan)
    m = game._packer.unpack(memory)
    assert m["free_blocked"][0] == 0.0 and m["free_applied"][0] == 1.0


FACING_AWAY = """
agents:
  - {name: R1, start: [0.0, 0.0, 2.3], goal: [0.3, 0.0]}
  - {name: R2, start: [-3.0, 4.0, 0.0], goal: [3.0, 4.0]}
simulation: {time_limit: 16.0}
"""


@pytest.mark.parametrize("solver,goal_turn", [("sqp-rti", True), ("snopt", True), ("sqp-rti", False)])
def test_a_robot_short_of_its_goal_and_facing_away_turns_and_arrives(solver, goal_turn):
    """0.3 m from its goal, facing 130 degrees away: turning round costs the OCP more effort
    than the 4 s horizon wins back, so the plan stands. homotopy.goal_turn turns it in place
    toward its goal after stall_time, and the game drives it home; without it (the paper's
    configuration) it stays 0.3 m short for good."""
    from drake_homogame.config import load_scenario_text

    scenario = apply_overrides(load_scenario_text(FACING_AWAY),
                               [f"game.solver={solver}", f"homotopy.goal_turn={str(goal_turn).lower()}"])
    metrics = compute_metrics(simulate(scenario))
    r1 = metrics["agents"][0]
    assert metrics["collisions"] == 0
    if goal_turn:
        assert r1["reached"] and r1["completion_time"] < 10.0
        assert metrics["goal_turns"] > 0
    else:
        assert not r1["reached"] and metrics.get("goal_turns", 0) == 0


def test_a_robot_far_from_its_goal_standing_and_facing_away_turns_along_its_path():
    """Beyond reach of its goal (4 m), a robot that has stood for stall_time facing away under
    a plan that stands (stress N = 8 seed 39: R5 stood 4.2 m short, 166 degrees off, for the
    last 20 s) turns in place toward where its selected path leads over the horizon (here
    north, up the path's first leg), not toward the goal's bearing; within reach, toward its
    goal; a robot whose plan drives on is left alone."""
    from drake_homogame.config import load_scenario_text

    scenario = load_scenario_text(FACING_AWAY.replace("goal: [0.3, 0.0]", "goal: [4.0, 0.0]"))
    game = HomotopyGame(scenario)
    c = scenario.control
    x = np.array([[0.0, 0.0, -2.5], [-3.0, 4.0, 0.0]])
    m = dict(game._packer.unpack(game.initial_memory()), watch_valid=[1.0], last_positions=x[:, :2].copy(),
             goal_turn_for=np.full(2, scenario.homotopy.stall_time))
    standing = np.repeat(x[:, None], c.horizon + 1, axis=1)
    paths = (np.array([[0.0, 0.0], [0.0, 3.0], [4.0, 0.0]]), game.straight_paths[1])
    turning, commands, _ = game._goal_turn(x, m, standing, paths)
    assert turning[0] and commands[0, 0] == 0.0 and commands[0, 1] < 0  # clockwise: -2.5 -> pi/2
    near = x.copy()
    near[0] = [2.5, 0.0, -0.5]  # 1.5 m from the goal: toward it (0 rad, counter-clockwise),
    south = (np.array([[2.5, 0.0], [2.5, -3.0], [4.0, 0.0]]), paths[1])  # not down its path
    m["last_positions"] = near[:, :2].copy()
    turning, commands, _ = game._goal_turn(near, m, np.repeat(near[:, None], c.horizon + 1, axis=1), south)
    assert turning[0] and commands[0, 1] > 0
    driving = standing.copy()
    driving[0, -1, :2] = [0.0, 1.5]
    turning, _, stood = game._goal_turn(x, m | {"last_positions": x[:, :2].copy()}, driving, paths)
    assert not turning[0] and stood[0] == 0.0


def test_the_deadlock_watch_waits_longer_for_a_robot_whose_plan_drives_on(crossing):
    """A robot standing under the free candidate counts towards a deadlock at full rate while
    its plan stands too, at 1 / WAIT_PATIENCE while the plan says it will drive on (a wait
    that usually ends by itself; a jam round a standing person still gets caught)."""
    from drake_homogame.game.homotopy_game import WAIT_PATIENCE

    game = HomotopyGame(crossing)
    x, _ = _mid_crossing(crossing, 0.3)
    T, dt = crossing.control.horizon, crossing.control.dt
    m = game._packer.unpack(game.initial_memory())
    standing = np.repeat(x[:, None, :], T + 1, axis=1)
    driving = standing.copy()
    driving[1, :, 0] += np.linspace(0.0, 1.0, T + 1)  # R2's plan drives 1 m
    m.update(watch_valid=[1.0], free_applied=[1.0], last_positions=x[:, :2].copy(), states=driving)
    stalled = game._watch(x, m)["stalled_for"]
    np.testing.assert_allclose(stalled, [dt, dt / WAIT_PATIENCE, dt])
    m.update(states=standing, stalled_for=np.full(3, crossing.homotopy.stall_time - dt))
    watch = game._watch(x, m)
    assert watch["free_blocked"][0] == crossing.homotopy.stall_time  # caught: the free candidate is out


def test_a_jam_is_judged_by_the_robots_the_watch_caught(crossing):
    """Two robots head-on, standing under plans that stand, while a third drives on: the
    watch catches the two, and a free plan that keeps them standing is their jam (NH-ORCA's
    step, or a roundabout, takes over) although the average over every robot short of its
    goal moves (stress N = 10 seed 23: two of ten stood 1.0 m apart from 8 s to the end)."""
    game = HomotopyGame(crossing)
    x, _ = _mid_crossing(crossing, 0.3)
    T, dt, stall = crossing.control.horizon, crossing.control.dt, crossing.homotopy.stall_time
    m = game._packer.unpack(game.initial_memory())
    standing = np.repeat(x[:, None, :], T + 1, axis=1)
    plan = standing.copy()
    plan[2, :, 0] += np.linspace(0.0, 2.0, T + 1)  # R3 drives on 2 m
    m.update(watch_valid=[1.0], free_applied=[1.0], last_positions=x[:, :2].copy(), states=plan,
             stalled_for=np.array([stall - dt, stall - dt, 0.0]))
    watch = game._watch(x, m)
    np.testing.assert_array_equal(watch["caught"], [1.0, 1.0, 0.0])
    assert not game._jammed(plan, x) and game._jammed(plan, x, watch["caught"])
    # while the free candidate stays out the caught ones are remembered; then forgotten
    m.update(watch, free_applied=[0.0])
    np.testing.assert_array_equal(game._watch(x, m)["caught"], [1.0, 1.0, 0.0])
    m.update(free_blocked=[dt / 2])
    assert not np.any(game._watch(x, m)["caught"])


def _ring(n: int, radius: float, time_limit: float) -> str:
    """n robots on a ring, facing its centre, each bound for the opposite side."""
    lines = ["agents:"]
    for k in range(n):
        a = 2 * np.pi * k / n + 0.05 * k
        lines.append(f"  - {{name: R{k + 1}, start: [{radius * np.cos(a):.3f}, {radius * np.sin(a):.3f}, "
                     f"{a + np.pi:.3f}], goal: [{-radius * np.cos(a):.3f}, {-radius * np.sin(a):.3f}]}}")
    return "\n".join(lines) + f"\nsimulation: {{time_limit: {time_limit}}}\n"


def test_a_jam_circulates_the_players_whose_goals_lie_across_it():
    """The roundabout's players: those the jammed free plan keeps standing, farther than
    ROUNDABOUT_HUB from the jam's centre, whose way to the goal leads through it; the lane
    is wide enough for their separations."""
    from drake_homogame.config import load_scenario_text

    scenario = load_scenario_text(_ring(7, 2.4, 30.0))
    game = HomotopyGame(scenario)
    x = np.array([a.start for a in scenario.agents])
    x[:6, :2] *= 0.9 / 2.4  # six jammed round the seventh, in the middle
    x[6, :2] = [0.05, 0.0]
    T = scenario.control.horizon
    standing = np.repeat(x[:, None, :], T + 1, axis=1)
    started = game._start_roundabout(x, standing)
    np.testing.assert_array_equal(started["roundabout_on"], [1, 1, 1, 1, 1, 1, 0])  # not the one in the middle
    lane = started["roundabout_lane"][0]
    assert 2 * lane * np.sin(np.pi / 6) >= game.separation  # six on the lane are far enough apart
    game._driven[2] = False  # a scripted player does not circulate
    np.testing.assert_array_equal(game._start_roundabout(x, standing)["roundabout_on"], [1, 1, 0, 1, 1, 1, 0])
    moving = standing.copy()
    moving[:, :, 0] += np.linspace(0.0, 2.0, T + 1)  # a plan that drives is no jam
    assert game._start_roundabout(x, moving) is None
    scenario.homotopy.roundabout_min = 6  # five would circulate: too few
    assert game._start_roundabout(x, standing) is None


def test_a_player_circulates_while_its_way_leads_through_the_jam_and_its_goal_is_not_far_round():
    """``_across``, round a centre at the origin, for a player at (0.9, 0): its goal 80 degrees
    counter-clockwise (inward) circulates; 80 degrees clockwise (280 round) goes straight;
    30 degrees round (the way leads outward) leaves; 0.1 rad round but inside the lane leaves."""
    from drake_homogame.config import load_scenario_text

    game = HomotopyGame(load_scenario_text(_ring(5, 2.4, 30.0)))
    polar = [(2.4, np.radians(80)), (2.4, np.radians(-80)), (2.4, np.radians(30)), (0.5, 0.1), (2.4, np.pi)]
    game.goals = np.array([[r * np.cos(a), r * np.sin(a)] for r, a in polar])
    x = np.zeros((5, 3))
    x[:, 0] = [0.9, 0.9, 0.9, 2.0, 0.9]
    np.testing.assert_array_equal(game._across(x, np.zeros(2)), [True, False, False, False, True])


def test_a_ring_of_seven_passes_round_the_middle_instead_of_jamming_in_it():
    """Seven robots on a ring, each bound for the opposite side. Their straight lines all
    cross in the middle just past the horizon: with homotopy.conflict_delay the free
    candidate's score counts those crossings, a joint class round the middle is taken before
    they meet, and all arrive within 2 s of free flow (9.6 s), with no jam and no roundabout.
    (Without it they meet in the middle and stand: the next test.)"""
    from drake_homogame.config import load_scenario_text

    metrics = compute_metrics(simulate(load_scenario_text(_ring(7, 2.4, 30.0))))
    assert metrics["collisions"] == 0
    assert all(a["reached"] and a["completion_time"] < 14.0 for a in metrics["agents"])
    assert metrics["roundabout_ticks"] == 0


def test_a_ring_jam_turns_into_a_roundabout_and_every_robot_arrives():
    """The same seven robots with the crossings past the horizon left out of the score
    (``homotopy.conflict_delay: false``): they meet in the middle and stand, no class is
    feasible and the free plan stands. homotopy.roundabout circulates them
    counter-clockwise round the jam until each one's way leads outward: all arrive, none
    collides. (Without it two of the seven are still short of their goals at 30 s, and the
    other five take 21-27 s.)"""
    from drake_homogame.config import load_scenario_text

    metrics = compute_metrics(simulate(load_scenario_text(
        _ring(7, 2.4, 30.0) + "homotopy: {conflict_delay: false}\n")))
    assert metrics["collisions"] == 0
    assert all(a["reached"] for a in metrics["agents"])
    assert metrics["roundabout_ticks"] > 0


def test_a_solve_budget_solves_at_most_that_many_candidates_and_keeps_the_last_class():
    """``homotopy.solve_budget``: besides the free candidate, at most B of Pi_top are solved,
    the previous tick's class among them when Pi_top offers it."""
    from drake_homogame.config import load_scenario_text
    from drake_homogame.game.homotopy_game import SKIPPED

    scenario = load_scenario_text(_ring(6, 3.0, 30.0))
    scenario.homotopy.solve_budget = 1
    c = scenario.control
    x, goals = _mid_crossing(scenario, 0.2)
    plan = homotopy_plan(x[:, :2], goals, scenario.planner, scenario.prefilter, c.v_ref * c.dt, c.dt)
    game = HomotopyGame(scenario)
    assert len(plan.top) > 1
    classes = [game.candidate_class(t) for t in plan.top[:game.K]]
    assert game._budgeted(classes, None) == [0]   # no previous class: the prefilter's best
    _, _, diag = game.step(x, game.initial_memory(), plan)
    assert diag["solved"] == 1.0
    assert all(diag[f"status_{k}"] == SKIPPED for k in range(1, len(classes)))
    assert game._budgeted(classes, classes[2]) == [2]   # the class applied last tick
    scenario.homotopy.solve_budget = 2
    assert game._budgeted(classes, classes[2]) == [0, 2]
