"""Candidate OCPs solved side by side in worker processes (issue 8: the K candidates of
Pi_top are independent problems).

Threads don't help here: neither SNOPT nor PIQP releases the GIL (two solves in two threads
took as long as one after the other). So ``CandidateSolver`` keeps ``workers`` processes
(spawned, BLAS pinned to one thread), each with its own copy of the same OCP built once.

The candidates go out one at a time, in index order, to this process and the workers; a
worker holds up to QUEUE_DEPTH of them (the one it solves and the next), so that it goes on
while this process is busy with a solve of its own (with one, it waited for this process's
next hand-out: at N = 12 this process solved 3 of the 4 tasks). A ``skip(k, earlier)`` rule
is asked before task k goes out, with the results known so far (those still being solved
are None), so a task it can already exclude is not solved. With a rule the first task (the
game's free candidate, which bounds the rest) is solved here, while the workers start on
the next ones (the rule asked then, with no result yet, excludes none); a task still being
solved once the rule excludes it is not waited for (its answer is dropped when it comes,
and the worker gets no lane of a map until then). At the end the rule is applied again in
index order on the final results, and a task excluded only by results it then drops is
solved after all (a bound that is not a true one, like the arrival bound when a plan cuts a
corner), so the kept results are those of solving one after the other, whatever the number
of workers (with PIQP, the same bit for bit: its solve depends on its task only; OSQP
warm-starts from the process's last duals). ``start`` hands one task to a free worker
ahead of the call it belongs to (the game's free candidate, while the planner plans in this
process): the next ``solve_in_order`` takes its answer for a task identical to it (the same
pickled bytes), and drops it otherwise. The workers start with the solver, which waits
until they are ready (spawning and building the OCP takes a few seconds: before the first
tick, not in it). A worker that dies — or never starts: a script
that spawns processes needs ``if __name__ == "__main__":`` — is dropped with one warning,
and its candidates are solved in the calling process: nothing is lost. ``close()`` stops the workers (``simulate`` does it
for a diagram it built); there is no ``__del__``: run by the garbage collector in the middle
of a real-time run, its joins could stall a tick. Workers are daemons: they end with the
program.
"""

from __future__ import annotations

import os
import sys
import warnings
from importlib import import_module
from multiprocessing import get_context
from multiprocessing.connection import wait
from multiprocessing.reduction import ForkingPickler

from ..interrupt import ignore_sigint
from ..threads import pin_blas_threads


def _serve(conn, ocp_args: tuple, plans: bool = True) -> None:
    """Worker loop: build the OCP once (and, ``plans``, load the planner's kernels), then
    answer ("solve", ocp.solve arguments) and ("map", fn, argument tuples) until told to stop."""
    pin_blas_threads()
    ignore_sigint()
    from . import make_ocp

    ocp = make_ocp(*ocp_args[:5], **ocp_args[5])
    if plans:  # now, not in a tick: the planner maps agents here
        import_module("drake_homogame.homotopy.planner").warm_up()
    conn.send("ready")
    while True:
        task = conn.recv()
        if task is None:
            return
        if task[0] == "map":
            conn.send([task[1](*args) for args in task[2]])
        else:  # ("solve", fn, tasks)
            conn.send([_solve(ocp, task[1], t) for t in task[2]])


def _worker(conn, ocp_args: tuple, plans: bool) -> None:
    """A worker process: ``_serve``, then out without the interpreter's teardown (it has
    nothing to clean up; unloading numba's compiled planner kernels took ~0.3 s of every stop)."""
    _serve(conn, ocp_args, plans)
    sys.stdout.flush()
    sys.stderr.flush()
    os._exit(0)


def _solve(ocp, fn, task: tuple):
    return ocp.solve(*task) if fn is None else fn(ocp, *task)


READY_TIMEOUT = 120.0  # s for a worker to start (import Drake, build the OCP)
QUEUE_DEPTH = 2  # tasks a worker holds: the one it solves and the next (``solve_in_order``)


class CandidateSolver:
    """``solve_in_order(tasks)`` = ``[ocp.solve(*t) for t in tasks]``, spread over processes;
    ``map`` for other per-item work (the planner's agents)."""

    def __init__(self, ocp, ocp_args: tuple, workers: int, plans: bool = True):
        """``plans``: whether ``map`` may use the workers (else it runs in this process, and
        the workers do not load the planner: 0.5 s less to start them)."""
        self.ocp = ocp                  # the calling process's own instance
        self.plans = plans
        self.ocp_args = ocp_args        # make_ocp(*ocp_args[:5], **ocp_args[5]) in each worker
        self.workers = max(0, int(workers))
        self._conns: list = []
        self._procs: list = []
        self._stale: dict = {}  # connection: answers still to come for tasks no longer needed
        self._started = None  # (connection, the pickled message) of the task ``start`` handed out
        if self.workers:
            self._start()

    def _start(self) -> None:
        ctx = get_context("spawn")
        for _ in range(self.workers):
            parent, child = ctx.Pipe()
            proc = ctx.Process(target=_worker, args=(child, self.ocp_args, self.plans), daemon=True)
            proc.start()
            self._conns.append(parent)
            self._procs.append(proc)
        import_module("drake_homogame.homotopy.planner").warm_up()  # this process's, while they start
        for conn in list(self._conns):  # wait here, not in the first tick
            try:
                if not (conn.poll(READY_TIMEOUT) and conn.recv() == "ready"):
                    raise EOFError
            except (OSError, EOFError):
                self._drop(conn)

    @property
    def live_workers(self) -> int:
        return len(self._conns)

    def _free_workers(self) -> list:
        """The workers not still solving an abandoned task (answers that have come are read)."""
        free = []
        for conn in list(self._conns):
            try:
                while self._stale.get(conn, 0) and conn.poll(0):
                    conn.recv()
                    self._stale[conn] -= 1
            except (OSError, EOFError):
                self._drop(conn)
                continue
            if not self._stale.get(conn, 0) and (self._started is None or conn is not self._started[0]):
                free.append(conn)
        return free

    def start(self, fn, task: tuple) -> bool:
        """Hand ``task`` (``fn(ocp, *task)``) to a free worker now, ahead of the next
        ``solve_in_order``, which takes its answer for an identical task; False (nothing
        sent) without a free worker (one still solving an abandoned task could keep the tick
        waiting) or with a task already started."""
        if self._started is not None:
            return False
        message = bytes(ForkingPickler.dumps(("solve", fn, [task])))
        for conn in self._free_workers():
            try:
                conn.send_bytes(message)
            except (OSError, EOFError):
                self._drop(conn)
                continue
            self._started = (conn, message)
            return True
        return False

    def _claim_started(self, fn, tasks: list):
        """(connection, k) for the task ``start`` handed out if tasks[k] is identical to it,
        else None (its answer is then dropped when it comes); either way no task is started
        any more."""
        if self._started is None:
            return None
        conn, message = self._started
        self._started = None
        if conn in self._conns:
            for k, task in enumerate(tasks):
                if bytes(ForkingPickler.dumps(("solve", fn, [task]))) == message:
                    return conn, k
            self._stale[conn] = self._stale.get(conn, 0) + 1
        return None

    def _deal(self, fn, items: list):
        """Send free worker w (1, 2, ...) its lane ``items[w::lanes]`` of a map; returns
        ``lanes`` and the (w, connection) pairs sent. A lane not sent (no such worker, or it
        died) is this process's to do; a worker still busy gets none."""
        free = self._free_workers() if self.plans else []
        lanes = len(free) + 1
        sent = []
        for w, conn in enumerate(free, start=1):
            if w < len(items):
                try:
                    conn.send(("map", fn, items[w::lanes]))
                    sent.append((w, conn))
                except (OSError, EOFError):
                    self._drop(conn)
        return lanes, sent

    def _gather(self, results: list, lanes: int, sent: list, items: list, here) -> None:
        """The sent lanes' answers into ``results[w::lanes]``; a lane whose worker died is
        done here, ``here(item)`` for each of its items."""
        for w, conn in sent:
            try:
                results[w::lanes] = conn.recv()
            except (OSError, EOFError):
                self._drop(conn)
                results[w::lanes] = [here(item) for item in items[w::lanes]]

    def solve_in_order(self, tasks: list, fn=None, skip=None) -> list:
        """``[ocp.solve(*t) for t in tasks]`` (or ``fn(ocp, *t)``, ``fn`` a module-level
        function), over this process and the workers; None for a task k with ``skip(k,
        results[:k])`` true, decided in index order as if the tasks were solved one after the
        other (see the module docstring)."""
        n = len(tasks)
        results: list = [None] * n
        busy: dict = {}  # connection: the tasks sent to its worker, in the order it answers them
        started = self._claim_started(fn, tasks)  # solved already, or being solved (``start``)
        if started is not None:
            busy[started[0]] = [started[1]]
        workers = self._free_workers()  # not one still solving an abandoned task
        upcoming = (k for k in range(n) if started is None or k != started[1])
        excluded = set()  # by the rule on the results in at the time

        def take():
            """The next task the rule cannot exclude yet (None: all handed out)."""
            for k in upcoming:
                if skip is None or not skip(k, results[:k]):
                    return k
                excluded.add(k)
            return None

        def lost(conn, ks):
            """A worker died: its tasks ``ks`` are solved here."""
            workers.remove(conn)
            self._drop(conn)
            for k in ks:
                results[k] = _solve(self.ocp, fn, tasks[k])

        def receive(conn):
            ks = busy.pop(conn)
            try:
                results[ks[0]] = conn.recv()[0]
            except (OSError, EOFError):
                lost(conn, ks)
                return
            if ks[1:]:
                busy[conn] = ks[1:]

        def receive_ready():
            """The answers already in."""
            for conn in list(busy):
                while conn in busy and conn.poll(0):
                    receive(conn)

        def hand_out():
            """Each worker gets the next tasks the rule cannot exclude yet, up to QUEUE_DEPTH
            sent and not answered: the one it solves and the next, so that it goes on without
            waiting for this process, busy with a solve of its own."""
            for conn in list(workers):
                while conn in workers and len(busy.get(conn, ())) < QUEUE_DEPTH:
                    k = take()
                    if k is None:
                        return
                    try:
                        conn.send(("solve", fn, [tasks[k]]))
                        busy.setdefault(conn, []).append(k)
                    except (OSError, EOFError):
                        lost(conn, [k] + busy.pop(conn, []))

        try:
            if skip is not None and started is None:  # the first task bounds the rest: solved
                first = take()  # here first, the workers meanwhile on the next (dropped if it excludes them)
                if first is not None:
                    hand_out()
                    results[first] = _solve(self.ocp, fn, tasks[first])
            while True:
                receive_ready()
                mine = take()
                hand_out()
                if mine is not None:
                    results[mine] = _solve(self.ocp, fn, tasks[mine])
                    continue
                for conn, ks in list(busy.items()):  # excluded meanwhile: not waited for
                    if skip is not None and all(skip(k, results[:k]) for k in ks):
                        busy.pop(conn)
                        self._stale[conn] = self._stale.get(conn, 0) + len(ks)
                        excluded.update(ks)
                if not busy:
                    break
                for conn in wait(list(busy)):  # nothing left to hand out: wait for one
                    receive(conn)
        except BaseException:  # (Ctrl-C) the answers still to come are not this call's
            for conn, ks in busy.items():
                self._stale[conn] = self._stale.get(conn, 0) + len(ks)
            raise
        if skip is not None:  # in index order, on the final results: as one after the other
            for k in range(n):
                if skip(k, results[:k]):
                    results[k] = None
                elif k in excluded:  # only by results since dropped: a bound that was not one
                    results[k] = _solve(self.ocp, fn, tasks[k])
        return results

    def map(self, fn, arg_tuples: list) -> list:
        """``[fn(*a) for a in arg_tuples]``, over the same lanes (``fn`` a module-level
        function; the homotopy planner's per-agent Algorithm 1)."""
        arg_tuples = list(arg_tuples)
        lanes, sent = self._deal(fn, arg_tuples)
        results: list = [None] * len(arg_tuples)
        theirs = {k for w, _ in sent for k in range(w, len(arg_tuples), lanes)}
        for k, a in enumerate(arg_tuples):
            if k not in theirs:
                results[k] = fn(*a)
        self._gather(results, lanes, sent, arg_tuples, lambda a: fn(*a))
        return results

    def _drop(self, conn) -> None:
        self._stale.pop(conn, None)
        if self._started is not None and self._started[0] is conn:
            self._started = None
        k = self._conns.index(conn)
        self._conns.pop(k)
        self._procs.pop(k).join(timeout=0.1)
        warnings.warn("game.parallel_candidates: a worker process died (a script that starts "
                      "processes needs `if __name__ == \"__main__\":`); its candidates are "
                      "solved in this process", RuntimeWarning, stacklevel=3)

    def close(self) -> None:
        for conn in self._conns:
            try:
                conn.send(None)
            except (OSError, EOFError):
                pass
        for proc in self._procs:
            proc.join(timeout=2.0)
            if proc.is_alive():
                proc.terminate()
        self._conns, self._procs, self._stale, self._started = [], [], {}, None

    def __getstate__(self):  # a pickled copy gets no processes
        return {"ocp": self.ocp, "ocp_args": self.ocp_args, "workers": 0, "plans": self.plans,
                "_conns": [], "_procs": [], "_stale": {}, "_started": None}
