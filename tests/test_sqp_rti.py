"""SQP-RTI mode: iterated it converges to the SNOPT solution; slack only when infeasible."""

import numpy as np
import pytest

from drake_homogame.diagram import simulate
from drake_homogame.game.baseline import BaselineGame
from drake_homogame.game.sqp_rti import SqpRtiOcp, qp_stage_times
from drake_homogame.metrics import compute_metrics, pair_distances


def _iterate(rti, x0, refs, guess, n):
    X, U = guess
    for _ in range(n):
        sol = rti.solve(x0, refs, X, U)   # an early step may still violate the constraints
        X, U = sol.states, sol.commands
    assert sol.success
    return sol


def _part_way(scenario, fraction):
    """The joint state ``fraction`` of the way along the straight lines, and its homotopy plan."""
    from drake_homogame.homotopy import homotopy_plan
    from drake_homogame.scenarios import along_straight_lines

    x = np.array([a.start for a in scenario.agents], float)
    x[:, :2] = along_straight_lines(scenario.agents, fraction)
    c = scenario.control
    plan = homotopy_plan(x[:, :2], np.array([a.goal for a in scenario.agents]),
                         scenario.planner, scenario.prefilter, c.v_ref * c.dt, c.dt)
    return x, plan


def _pair_distances(states):
    """Each pair's distance at stages 1..T of an OCP's states (N, T+1, 3): (pairs, T), in the
    order of ``metrics.pairs`` (that of a distance-coupled OCP's rows)."""
    return pair_distances(states[:, 1:].transpose(1, 0, 2)).T


def _about_to_meet(scenario):
    """The robots 0.3 of the way to their goals: in the crossing, about to meet."""
    from drake_homogame.scenarios import along_straight_lines

    x0 = np.array([a.start for a in scenario.agents], float)
    x0[:, :2] = along_straight_lines(scenario.agents, 0.3)
    return x0


def _converged_about_to_meet(scenario, field, values):
    """The distance-coupled crossing about to meet, iterated 15 steps from its references with
    ``game.<field>`` set to each of ``values``: x0, {value: (solution, the OCP's last_rows)}."""
    x0 = _about_to_meet(scenario)
    refs = BaselineGame(scenario).references(x0)
    solved = {}
    for value in values:
        setattr(scenario.game, field, value)
        rti = SqpRtiOcp(3, scenario.control, scenario.limits, scenario.weights, scenario.game, "distance")
        solved[value] = (_iterate(rti, x0, refs, rti.guess_from_references(x0, refs), 15), rti.last_rows)
    return x0, solved


@pytest.mark.parametrize("qp_solver", ["piqp", "osqp"])
def test_iterated_rti_converges_to_the_snopt_solution(crossing, qp_solver):
    crossing.game.rti_qp_solver = qp_solver
    crossing.game.rti_row_stride = 1        # every stage's row, on every step: SNOPT's problem
    crossing.game.rti_tail_step = 1
    crossing.game.solver = "snopt"
    game = BaselineGame(crossing)           # SNOPT
    x0 = _about_to_meet(crossing)            # separation is active
    refs = game.references(x0)
    guess = game.ocp.guess_from_references(x0, refs)
    crossing.game.major_feasibility_tolerance = 1e-6
    crossing.game.major_optimality_tolerance = 1e-6
    snopt = BaselineGame(crossing).ocp.solve(x0, refs, *guess)
    assert snopt.success
    rti = SqpRtiOcp(3, crossing.control, crossing.limits, crossing.weights, crossing.game, "distance")
    sol = _iterate(rti, x0, refs, guess, 25)
    assert sol.cost == pytest.approx(snopt.cost, rel=1e-3)
    np.testing.assert_allclose(sol.states[..., :2], snopt.states[..., :2], atol=0.01)
    # The separation is active (the constraint matters) and respected without slack.
    d = np.linalg.norm(sol.states[0, 1:, :2] - sol.states[1, 1:, :2], axis=1)
    assert d.min() == pytest.approx(1.0, abs=5e-3)
    assert np.max(rti.last_slack) <= crossing.game.rti_qp_tolerance  # zero, to QP accuracy


@pytest.mark.parametrize("qp_solver", ["piqp", "osqp"])
def test_slack_is_used_only_when_the_problem_is_infeasible(crossing, qp_solver):
    crossing.game.rti_qp_solver = qp_solver
    rti = SqpRtiOcp(2, crossing.control, crossing.limits, crossing.weights, crossing.game, "distance")
    T = crossing.control.horizon
    # Feasible: two robots side by side, both going the same way.
    x0 = np.array([[0.0, 0.0, 0.0], [0.0, 1.5, 0.0]])
    refs = np.stack([np.column_stack([np.linspace(0, 2, T + 1), np.full(T + 1, y)]) for y in (0.0, 1.5)])
    _iterate(rti, x0, refs, rti.guess_from_references(x0, refs), 3)
    assert np.max(rti.last_slack) <= crossing.game.rti_qp_tolerance
    # Infeasible as linearized: references that run the robots into each other at full speed
    # while the margin (d0 = 0.5 m, ramping at v_max dt per step) cannot be met.
    x0 = np.array([[0.0, 0.0, 0.0], [0.5, 0.0, np.pi]])
    refs = np.stack([np.column_stack([np.linspace(0, 2, T + 1), np.zeros(T + 1)]),
                     np.column_stack([np.linspace(0.5, -1.5, T + 1), np.zeros(T + 1)])])
    X, U = rti.guess_from_references(x0, refs)
    rti.solve(x0, refs, X, U)
    assert np.max(rti.last_slack) > 1e-3


@pytest.mark.parametrize("qp_solver", ["piqp", "osqp"])
def test_the_first_control_box_bounds_u0_and_is_lifted_again(crossing, qp_solver):
    """``first_control`` bounds u_0 of every player in both QP solvers, the next solve
    without it has the limits again, and the other steps keep the limits."""
    crossing.game.rti_qp_solver = qp_solver
    rti = SqpRtiOcp(2, crossing.control, crossing.limits, crossing.weights, crossing.game, "distance")
    T = crossing.control.horizon
    x0 = np.array([[0.0, 0.0, 0.0], [0.0, 1.5, 0.0]])
    refs = np.stack([np.column_stack([np.linspace(0, 3, T + 1), np.full(T + 1, y)]) for y in (0.0, 1.5)])
    guess = rti.guess_from_references(x0, refs)
    box = (np.array([[0.0, -0.1], [0.0, -0.1]]), np.array([[0.1, 0.1], [0.2, 0.1]]))
    for _ in range(2):  # the second solve takes PIQP's update path
        bounded = rti.solve(x0, refs, *guess, first_control=box)
        assert np.all(bounded.commands[:, 0] >= box[0] - 1e-9) and np.all(bounded.commands[:, 0] <= box[1] + 1e-9)
        assert bounded.commands[:, 0, 0] == pytest.approx([0.1, 0.2], abs=1e-3)  # the references pull at v_max
        assert bounded.commands[:, 1:, 0].max() == pytest.approx(crossing.limits.v_max, abs=1e-3)
    free = rti.solve(x0, refs, *guess)
    assert free.commands[:, 0, 0] == pytest.approx([crossing.limits.v_max] * 2, abs=1e-3)


def test_homotopy_game_with_sqp_rti_reaches_goals(crossing):
    crossing.game.solver = "sqp-rti"
    m = compute_metrics(simulate(crossing))
    assert m["success"] and m["collisions"] == 0
    assert m["min_inter_agent_distance"] >= 0.95


def test_candidates_solved_in_a_worker_process_equal_the_sequential_solves(crossing):
    from drake_homogame.game.homotopy_game import HomotopyGame
    from drake_homogame.game.parallel import CandidateSolver
    from drake_homogame.homotopy.planner import plan_all

    crossing.game.solver = "sqp-rti"
    crossing.game.parallel_candidates = 1
    game = HomotopyGame(crossing)
    try:
        assert game.solver.live_workers == 1
        x, plan = _part_way(crossing, 0.3)
        c = crossing.control
        refs = [game.references(x, cand) for cand in plan.top]
        tasks = [(x, r, *game.ocp.guess_from_references(x, r)) for r in refs]
        assert len(tasks) >= 2
        parallel = game.solver.solve_in_order(tasks)
        assert game.solver.live_workers == 1   # the worker did its share
        for task, p in zip(tasks, parallel):  # the same bit for bit, whatever solved before
            s = game.ocp.solve(*task)
            assert p.success == s.success and p.cost == s.cost
            np.testing.assert_array_equal(p.states, s.states)
        # A bound rule is applied in index order, as one after the other, with a worker or
        # not: "skip a task whose bound is no better than an earlier result" (tasks 1 and 3
        # can never win, 0 and 2 always).
        four = [tasks[0], tasks[1], tasks[0], tasks[1]]
        bound = [-np.inf, np.inf, -np.inf, np.inf]
        by_bound = lambda k, earlier: any(r is not None and r.cost <= bound[k] for r in earlier)  # noqa: E731
        for solver in (game.solver, CandidateSolver(game.ocp, game.solver.ocp_args, 0)):
            kept = solver.solve_in_order(four, skip=by_bound)
            assert [r is None for r in kept] == [False, True, False, True]
            assert kept[2].cost == pytest.approx(parallel[0].cost, rel=1e-9)
        # The planner's agents spread over the same workers: the same paths.
        goals = np.array([a.goal for a in crossing.agents])
        seq = plan_all(x[:, :2], goals, crossing.planner, c.v_ref * c.dt)
        par = plan_all(x[:, :2], goals, crossing.planner, c.v_ref * c.dt, game.solver)
        assert game.solver.live_workers == 1
        assert [[(p.codes, p.points.tolist()) for p in agent] for agent in par] == \
            [[(p.codes, p.points.tolist()) for p in agent] for agent in seq]
        # A worker still solving a task no longer needed gets no new one until its answer
        # has come; that answer is dropped, not taken for the next task's.
        conn = game.solver._conns[0]
        conn.send(("solve", None, [tasks[1]]))
        game.solver._stale[conn] = 1
        if not game.solver._free_workers():  # still solving it
            assert conn.poll(30)
        assert game.solver._free_workers() == [conn] and not game.solver._stale[conn]
        again = game.solver.solve_in_order(tasks)
        assert [a.cost for a in again] == pytest.approx([p.cost for p in parallel], rel=1e-9)
        # A worker that dies is dropped with a warning; its candidates are solved here.
        game.solver._procs[0].kill()
        game.solver._procs[0].join()
        with pytest.warns(RuntimeWarning, match="worker process died"):
            again = game.solver.solve_in_order(tasks)
        assert game.solver.live_workers == 0
        assert [a.cost for a in again] == pytest.approx([p.cost for p in parallel], rel=1e-9)
    finally:
        game.solver.close()


def test_screened_rows_leave_the_step_unchanged():
    """Coupling rows satisfied by more than rti_screen_distance stay out of the QP; the step
    is the one with every row (the rows left out stay inactive), and the QP is smaller (N = 6)."""
    from drake_homogame.game.homotopy_game import HomotopyGame
    from drake_homogame.scenarios import random_scenario

    scenario = random_scenario(6, 0)
    scenario.game.solver = "sqp-rti"
    scenario.game.rti_row_stride = 1        # screening alone (the stride: the next test)
    scenario.game.rti_qp_tolerance = 1e-7   # compare the QPs' solutions, not their accuracy
    game = HomotopyGame(scenario)
    x, plan = _part_way(scenario, 0.25)   # some pairs about to meet
    refs = game.references(x, plan.top[0])
    guess = game.ocp.guess_from_references(x, refs)
    screened = game.ocp.solve(x, refs, *guess, max_steps=1)
    kept, rows = game.ocp.last_rows
    assert kept < 0.8 * rows
    scenario.game.rti_screen_distance = 1000.0
    full_ocp = HomotopyGame(scenario).ocp
    full = full_ocp.solve(x, refs, *guess, max_steps=1)
    assert full_ocp.last_rows == (rows, rows)
    assert screened.success == full.success
    np.testing.assert_allclose(screened.states, full.states, atol=1e-3)  # a row lost: 0.2 m


def test_rows_off_the_stride_stay_out_of_the_qp_and_every_stage_keeps_its_distance(crossing):
    """rti_row_stride = 3: rows well clear of their bound are in the QP at stages 1, 4, 7, ...
    and T only, yet the iterated solution keeps every stage's pair min_distance apart, at the
    cost of the solution with every row (the crossing about to meet: rows active)."""
    _, solved = _converged_about_to_meet(crossing, "rti_row_stride", (1, 3))
    solutions = {stride: sol for stride, (sol, _) in solved.items()}
    assert solved[3][1][0] < 0.8 * solved[1][1][0]   # rows in the QP
    d = _pair_distances(solutions[3].states)
    assert d.min() == pytest.approx(crossing.game.min_distance, abs=5e-3)  # active, and kept
    assert solutions[3].cost == pytest.approx(solutions[1].cost, rel=1e-3)


def test_rows_near_their_bound_keep_every_stage_and_rows_clear_of_it_only_the_strides(crossing):
    """rti_row_stride = 3 at the crossing about to meet: a row within 0.2 m of min_distance at
    the linearization point is in the QP with its pair's two stages either side, one 0.2-1.5 m
    clear of it only at stages 1, 4, ..., T, one farther (screened) at none."""
    crossing.game.rti_row_stride = 3
    crossing.game.rti_tail_step = 1         # a QP stage on every step (the tail: its own test)
    rti = SqpRtiOcp(3, crossing.control, crossing.limits, crossing.weights, crossing.game, "distance")
    x0 = _about_to_meet(crossing)
    refs = BaselineGame(crossing).references(x0)
    X, U = rti.guess_from_references(x0, refs)
    seen = {}
    solve_qp = rti._solve_qp

    def spy(q, z0, keep):
        seen["keep"] = keep.reshape(len(rti.pairs), -1).copy()
        return solve_qp(q, z0, keep)

    rti._solve_qp = spy
    rti.solve(x0, refs, X, U, max_steps=1)
    clear = _pair_distances(X) - crossing.game.min_distance   # rows (0, 1), (0, 2), (1, 2)
    T = rti.horizon
    on_stride = np.broadcast_to((np.arange(T) % 3 == 0) | (np.arange(T) == T - 1), clear.shape)
    near, screened = clear < 0.2, clear >= crossing.game.rti_screen_distance
    around = near.copy()
    for shift in (1, 2):
        around[:, shift:] |= near[:, :-shift]
        around[:, :-shift] |= near[:, shift:]
    assert near.any() and (~around & ~screened & ~on_stride).any()   # both kinds are there
    np.testing.assert_array_equal(seen["keep"], ~screened & (around | on_stride))


def test_the_qp_has_a_stage_on_every_step_up_to_rti_fine_stages_then_every_tail_step():
    np.testing.assert_array_equal(qp_stage_times(40, 10, 2), np.r_[0:11, 12:41:2])
    np.testing.assert_array_equal(qp_stage_times(9, 4, 2), [0, 1, 2, 3, 4, 6, 8, 9])  # and the end
    np.testing.assert_array_equal(qp_stage_times(40, 10, 1), np.arange(41))   # the paper's OCP
    np.testing.assert_array_equal(qp_stage_times(5, 10, 2), np.arange(6))


def test_the_horizons_tail_holds_each_control_two_steps_and_keeps_every_steps_distance(crossing):
    """rti_tail_step = 2 after rti_fine_stages = 10, at the crossing about to meet (rows
    active): the QP has a stage every other step in the tail, yet the plan is on every step:
    each tail control held two steps, the states the controls' exact rollout, every step's
    pairs min_distance apart (to 5 mm, between the QP's stages), and the cost of the plan
    solved with a stage on every step."""
    from drake_homogame.dynamics import rollout

    x0, solved = _converged_about_to_meet(crossing, "rti_tail_step", (1, 2))
    solutions = {tail: sol for tail, (sol, _) in solved.items()}
    assert solved[2][1][1] == 3 * 25 and solved[1][1][1] == 3 * 40   # rows: 10 stages, 15 of two steps
    X, U = solutions[2].states, solutions[2].commands
    assert X.shape == (3, 41, 3) and U.shape == (3, 40, 2)
    np.testing.assert_array_equal(U[:, 10::2], U[:, 11::2])
    np.testing.assert_allclose(rollout(x0, U, crossing.control.dt), X, atol=1e-3)
    assert _pair_distances(X).min() == pytest.approx(crossing.game.min_distance, abs=5e-3)
    assert solutions[2].cost == pytest.approx(solutions[1].cost, rel=1e-2)


def test_simulate_stops_its_worker_processes(crossing):
    import multiprocessing

    crossing.game.solver = "sqp-rti"
    crossing.game.parallel_candidates = 1
    crossing.simulation.time_limit = 0.5
    before = len(multiprocessing.active_children())
    result = simulate(crossing)
    assert len(result.times) > 1
    assert len(multiprocessing.active_children()) == before


def test_with_a_candidate_worker_the_run_is_the_same_bit_for_bit_and_the_free_candidate_starts_ahead(
        crossing, monkeypatch):
    import dataclasses

    from drake_homogame.game.parallel import CandidateSolver

    crossing.game.solver = "sqp-rti"
    crossing.simulation.time_limit = 1.5
    import drake_homogame.systems.planner as planner_system

    claimed, calls = [], []
    claim, start, plan = CandidateSolver._claim_started, CandidateSolver.start, planner_system.plan_for_players
    monkeypatch.setattr(CandidateSolver, "_claim_started",
                        lambda self, fn, tasks: claimed.append(claim(self, fn, tasks)) or claimed[-1])
    monkeypatch.setattr(CandidateSolver, "start", lambda *a: calls.append(start(*a)) or calls[-1])
    monkeypatch.setattr(planner_system, "plan_for_players", lambda *a: calls.append("plan") or plan(*a))
    alone = simulate(dataclasses.replace(crossing, game=dataclasses.replace(crossing.game, parallel_candidates=0)))
    assert claimed == [None] * len(claimed)
    assert calls == ["plan"] * len(claimed)                  # no worker: nothing started
    claimed.clear(), calls.clear()
    crossing.game.parallel_candidates = 1
    worker = simulate(crossing)
    np.testing.assert_array_equal(worker.states, alone.states)
    ticks = len(worker.times) - 1
    started = calls[0::2]
    assert calls[1::2] == ["plan"] * ticks and len(started) == len(claimed) == ticks  # before the planner
    assert started[0]  # and later whenever the worker is not still solving an abandoned task
    assert [c is not None and c[1] == 0 for c in claimed] == started  # taken whenever started


def test_a_qp_with_every_coupling_row_screened_out_still_solves(crossing):
    crossing.game.rti_qp_solver = "piqp"
    rti = SqpRtiOcp(2, crossing.control, crossing.limits, crossing.weights, crossing.game, "homotopy")
    T = crossing.control.horizon
    x0 = np.array([[0.0, 0.0, 0.0], [0.0, 20.0, 0.0]])   # 20 m apart, side by side
    refs = np.stack([np.column_stack([np.linspace(0, 2, T + 1), np.full(T + 1, y)]) for y in (0.0, 20.0)])
    sol = rti.solve(x0, refs, *rti.guess_from_references(x0, refs))
    stages = len(qp_stage_times(T, crossing.game.rti_fine_stages, crossing.game.rti_tail_step)) - 1
    assert rti.last_rows == (0, 2 * stages)
    assert sol.success and sol.states[0, -1, 0] > 1.5   # drives along its reference


def test_a_candidate_left_far_from_feasible_is_given_up_for_the_tick():
    """rti_give_up_violation: a step that leaves the nonlinear violation above it ends the
    candidate's tick (its iterate is returned for the next tick); below it, the steps go on."""
    from drake_homogame.game.homotopy_game import HomotopyGame
    from drake_homogame.scenarios import random_scenario

    scenario = random_scenario(6, 0)
    scenario.game.solver = "sqp-rti"
    scenario.game.rti_give_up_violation = 1e9   # off
    game = HomotopyGame(scenario)
    ocp = game.ocp
    x, plan = _part_way(scenario, 0.25)
    tol = scenario.game.rti_violation_tolerance
    for candidate in plan.top:   # one whose first step does not pass the check, the next does
        refs = game.references(x, candidate)
        guess = ocp.guess_from_references(x, refs)
        one = ocp.solve(x, refs, *guess, max_steps=1)
        v1 = ocp.last_violation
        full = ocp.solve(x, refs, *guess)
        if v1 > tol and ocp.last_steps >= 2:
            break
    else:
        pytest.fail("no candidate needs more than one step")
    steps_full = ocp.last_steps
    scenario.game.rti_give_up_violation = (tol + v1) / 2   # the first step leaves more
    given_up = ocp.solve(x, refs, *guess)
    assert ocp.last_steps == 1 and not given_up.success
    np.testing.assert_allclose(given_up.states, one.states)   # the iterate, for the next tick
    scenario.game.rti_give_up_violation = 2 * v1             # the first step leaves less
    again = ocp.solve(x, refs, *guess)
    assert ocp.last_steps == steps_full and again.success == full.success
    np.testing.assert_allclose(again.states, full.states)


@pytest.mark.parametrize("swings", [True, False])
def test_a_patient_solve_gives_up_once_its_violation_stops_falling(crossing, monkeypatch, swings):
    """A patient solve (the retry before a fallback) ignores rti_min_contraction, but gives up
    once PATIENT_WINDOW steps in a row bring the violation no lower than PATIENT_PROGRESS times
    the lowest before them: one that swings between two linearizations ends there (at N = 12
    a third of the patient solves swung 9 steps for nothing); one that keeps contracting,
    however slowly, takes all its PATIENT_STEPS times the steps."""
    from drake_homogame.game import sqp_rti

    x0 = _about_to_meet(crossing)
    refs = BaselineGame(crossing).references(x0)
    rti = SqpRtiOcp(3, crossing.control, crossing.limits, crossing.weights, crossing.game, "distance")
    # the check after each step reports these violations [m], all above the tolerance
    falling = [1.0 * 0.8 ** n for n in range(20)]  # 0.8 a step: no early give-up (min_contraction 0.5 would)
    swinging = [1.0, 0.5, 2.0, 0.6, 2.0, 0.55, 2.1, 0.6, 2.0]
    reported = iter(swinging if swings else falling)
    monkeypatch.setattr(sqp_rti.SqpRtiOcp, "_worst_violation", lambda self, values: next(reported))
    sol = rti.solve(x0, refs, *rti.guess_from_references(x0, refs), patient=True)
    assert not sol.success
    steps = sqp_rti.PATIENT_STEPS * crossing.game.rti_iterations
    # swinging: after step 5 the last three (2.0, 0.6, 2.0) are no lower than 0.9 x 0.5
    assert rti.last_steps == (5 if swings else steps)


def test_the_nonlinear_check_covers_every_ordered_pair(crossing):
    """SqpRtiOcp.violation (all pairs at once) is the worst g_h^{ij}_k of the per-pair function."""
    from drake_homogame.game.ocp import homotopy_constraint_values

    rti = SqpRtiOcp(3, crossing.control, crossing.limits, crossing.weights, crossing.game, "homotopy")
    T = crossing.control.horizon
    rng = np.random.default_rng(0)
    X = np.concatenate([rng.uniform(-2, 2, (3, T + 1, 2)), np.zeros((3, T + 1, 1))], axis=2)
    refs = rng.uniform(-2, 2, (3, T + 1, 2))
    margins = rng.uniform(0.5, 1.0, (len(rti.pairs), T))
    worst = max(homotopy_constraint_values(X[i, 1:, :2], X[j, 1:, :2], refs[i, 1:], m, 1e-6)[0].max()
                for (i, j), m in zip(rti.pairs, margins))
    assert worst > 0 and rti.violation(X, refs, margins) == pytest.approx(worst, rel=1e-12)


def test_after_a_tick_where_every_candidate_fails_the_next_continues_from_its_iterates(crossing):
    """SQP-RTI iterates across ticks through failed ticks too: after a tick where every
    candidate failed, the memory holds that tick's iterates (not an older tick's plans), so
    each class's retry starts where it stopped instead of repeating the same step."""
    from drake_homogame.game.homotopy_game import HomotopyGame

    crossing.game.solver = "sqp-rti"
    crossing.game.rti_violation_tolerance = 1e-12   # no step passes the check
    crossing.homotopy.free_candidate = False        # (its distance rows can all be inactive)
    crossing.homotopy.retry_failed = False          # (a patient retry may converge exactly)
    game = HomotopyGame(crossing)
    x, plan = _part_way(crossing, 0.3)
    solved = len(plan.top[:game.K])
    memory = game.initial_memory()
    iterates = []
    for _ in range(2):
        _, memory, diag = game.step(x, memory, plan)
        assert diag["solved"] == 0 and diag["failures"] == 1
        m = game._packer.unpack(memory)
        assert m["cache_age"][0] == 0 and m["cache_valid"].sum() == solved
        assert np.all(m["cache_failed"][:solved] == 1)
        iterates.append(m["cache_commands"][:solved].copy())
    assert not np.allclose(iterates[0], iterates[1])   # the second tick stepped on from the first
