"""CandidateSolver's hand-out (game/parallel.py) with a worker served by a thread: the results
kept are those of solving one after the other, whatever finishes when."""

import threading
import time
import types
from multiprocessing import Pipe

import numpy as np
import pytest

from drake_homogame.game.parallel import CandidateSolver


def _solve(ocp, value, delay):
    time.sleep(delay)
    return types.SimpleNamespace(cost=value)


_NEXT_STARTED = threading.Event()


def _solve_overlapping(ocp, value, waits):
    """Task ``waits``: wait (at most 10 s) for the other to start; the other: start."""
    if not waits:
        _NEXT_STARTED.set()
    return types.SimpleNamespace(cost=value, overlapped=_NEXT_STARTED.wait(10.0) if waits else None)


def _serve(conn):
    while True:
        task = conn.recv()
        if task is None:
            return
        try:
            conn.send([task[1](None, *t) for t in task[2]])
        except OSError:  # the solver closed meanwhile: an answer no one waits for
            return


@pytest.fixture
def solver():
    """A CandidateSolver with one worker served by a thread, closed after the test."""
    solver = CandidateSolver(None, None, 0)
    parent, child = Pipe()
    threading.Thread(target=_serve, args=(child,), daemon=True).start()
    solver._conns = [parent]
    solver._procs = [types.SimpleNamespace(join=lambda timeout=None: None, is_alive=lambda: False)]
    yield solver
    solver.close()


def _by_bound(bound):
    return lambda k, earlier: bound[k] >= min((r.cost for r in earlier if r is not None), default=np.inf)


def test_a_worker_keeps_the_sequential_results_even_when_a_bound_is_not_one(solver):
    # task 2's bound (5) is above its score (1): on part of the results it excludes task 3,
    # which one after the other is solved (and wins)
    tasks = [(10, 0.0), (3, 0.3), (1, 0.0), (2.5, 0.0)]
    skip = _by_bound([-np.inf, 0.0, 5.0, 2.0])
    sequential = CandidateSolver(None, None, 0).solve_in_order(tasks, _solve, skip)
    parallel = solver.solve_in_order(tasks, _solve, skip)
    assert [r and r.cost for r in parallel] == [r and r.cost for r in sequential] == [10, 3, None, 2.5]


def test_a_task_excluded_while_a_worker_solves_it_is_not_waited_for_and_its_answer_dropped(solver):
    # the worker solves task 1 while task 0 is solved here, then gets task 4 (slow) while
    # task 3 is solved here; task 3's result then excludes it
    tasks = [(10, 0.2), (20, 0.0), (30, 0.0), (1, 0.2), (5, 2.0)]
    skip = _by_bound([-np.inf] * 4 + [3.0])
    conn = solver._conns[0]
    kept = solver.solve_in_order(tasks, _solve, skip)
    assert [r and r.cost for r in kept] == [10, 20, 30, 1, None]
    assert solver._stale[conn] == 1            # not waited for
    assert solver._free_workers() == []        # still busy with it: no new work
    again = solver.solve_in_order([(7, 0.0), (6, 0.0)], _solve)
    assert [r.cost for r in again] == [7, 6]   # solved here, not taken from the old answer
    assert conn.poll(30)
    assert solver._free_workers() == [conn] and solver._stale[conn] == 0
    assert [r.cost for r in solver.solve_in_order([(4, 0.0), (3, 0.0)], _solve)] == [4, 3]


def test_the_worker_starts_on_the_next_task_while_the_first_that_bounds_it_is_solved_here(solver):
    # the first task (the free candidate) bounds the rest, but the worker does not sit idle
    # while it is solved: it takes the next one, kept as the rule allows
    _NEXT_STARTED.clear()
    kept = solver.solve_in_order([(10, True), (20, False)], _solve_overlapping, _by_bound([-np.inf, 5.0]))
    assert kept[0].overlapped              # task 1 started before task 0 was done here
    assert [r and r.cost for r in kept] == [10, 20]


def _solve_where(ocp, value, delay):
    """``_solve``, and which thread solved it (the worker's, or this process's main thread)."""
    time.sleep(delay)
    return types.SimpleNamespace(cost=value, by=threading.current_thread().name)


def test_a_task_started_ahead_is_solved_once_by_the_worker_while_this_process_maps(solver):
    # the game's free candidate, started before the planner: the planner's map stays in this
    # process, and the tick's identical task takes the worker's answer
    assert solver.start(_solve_where, (10, 0.3))
    assert not solver.start(_solve_where, (11, 0.0))      # one at a time
    mapped = solver.map(_solve_where, [(None, 1, 0.0), (None, 2, 0.0)])
    assert {r.by for r in mapped} == {"MainThread"}
    kept = solver.solve_in_order([(10, 0.3), (20, 0.0), (30, 0.0)], _solve_where, _by_bound([-np.inf, 5.0, 5.0]))
    assert [r.cost for r in kept] == [10, 20, 30]
    assert kept[0].by != "MainThread"                     # the started answer, not a new solve
    assert not solver._stale.get(solver._conns[0])


def test_a_task_started_ahead_that_the_tick_does_not_ask_for_is_dropped(solver):
    conn = solver._conns[0]
    assert solver.start(_solve_where, (10, 0.0))
    kept = solver.solve_in_order([(10, 0.1), (20, 0.0)], _solve_where)  # not the same task
    assert [r.cost for r in kept] == [10, 20]
    assert conn.poll(30)
    assert solver._free_workers() == [conn] and solver._stale[conn] == 0  # its answer read, dropped


def test_a_busy_worker_holds_the_next_task_and_takes_it_without_waiting_for_this_process(solver):
    # the started task is slow: this process takes the next task, and the worker the one
    # after, queued behind the started one, while this process still solves (slow) its own
    assert solver.start(_solve_where, (10, 0.3))
    tasks = [(10, 0.3), (20, 1.0), (30, 0.0), (40, 0.0)]
    kept = solver.solve_in_order(tasks, _solve_where, _by_bound([-np.inf] * 4))
    assert [r.cost for r in kept] == [10, 20, 30, 40]
    assert [r.by != "MainThread" for r in kept] == [True, False, True, False]


def test_no_task_starts_ahead_on_a_worker_still_solving_an_abandoned_one(solver):
    # the tick would wait for the abandoned solve to get the started answer: it solves the
    # task itself instead
    conn = solver._conns[0]
    kept = solver.solve_in_order([(10, 0.2), (20, 0.0), (30, 0.0), (1, 0.2), (5, 1.0)], _solve,
                                 _by_bound([-np.inf] * 4 + [3.0]))
    assert kept[4] is None and solver._stale[conn] == 1   # task 4 abandoned, still being solved
    assert not solver.start(_solve_where, (7, 0.0))
    again = solver.solve_in_order([(7, 0.0), (8, 0.0)], _solve_where)
    assert [r.cost for r in again] == [7, 8] and {r.by for r in again} == {"MainThread"}
    assert conn.poll(30)
    assert solver._free_workers() == [conn] and solver._stale[conn] == 0
    assert solver.start(_solve_where, (7, 0.0))          # free again
    assert solver.solve_in_order([(7, 0.0)], _solve_where)[0].by != "MainThread"


def test_a_solver_that_does_not_plan_keeps_the_planners_map_in_this_process(solver):
    # the game with a free candidate (plans=False): its worker holds the free candidate's task
    # while the planner plans, so it never gets a lane of the map, but still solves candidates
    solver.plans = False
    mapped = solver.map(_solve_where, [(None, k, 0.0) for k in range(4)])
    assert [r.cost for r in mapped] == [0, 1, 2, 3]
    assert {r.by for r in mapped} == {"MainThread"}
    kept = solver.solve_in_order([(10, 0.2), (20, 0.2)], _solve_where)
    assert [r.cost for r in kept] == [10, 20]
    assert len({r.by for r in kept}) == 2                 # one of them in the worker
