"""Candidate OCPs solved side by side in worker processes (issue 8: the K candidates of
Pi_top are independent problems).

Threads don't help here: neither SNOPT nor PIQP releases the GIL (two solves in two threads
took as long as one after the other). So ``CandidateSolver`` keeps ``workers`` processes
(spawned, BLAS pinned to one thread), each with its own copy of the same OCP built once, and
deals the candidates out in lanes: candidate k to lane k mod (1 + workers), lane 0 the
calling process; each worker gets its lane in one message and solves it through, so no lane
waits for another between candidates (the batches of 1 + workers used before waited for the
slowest solve of each). A ``skip(k, earlier)`` rule is applied in index order over the
results, as if solved one after the other: a candidate is not solved when its rule is known
to hold before it starts (every earlier result in), else solved and then dropped, so which
results are kept does not depend on the number of workers. The workers start with the
solver, which waits until they are ready (spawning and building the OCP takes a few
seconds: before the first tick, not in it). A worker that dies — or never starts: a script
that spawns processes needs ``if __name__ == "__main__":`` — is dropped with one warning,
and its candidates are solved in the calling process: nothing is lost. ``close()`` stops the workers (``simulate`` does it
for a diagram it built); there is no ``__del__``: run by the garbage collector in the middle
of a real-time run, its joins could stall a tick. Workers are daemons: they end with the
program.
"""

from __future__ import annotations

import warnings
from importlib import import_module
from multiprocessing import get_context

from ..interrupt import ignore_sigint
from ..threads import pin_blas_threads


def _serve(conn, ocp_args: tuple) -> None:
    """Worker loop: build the OCP once, then answer ("solve", ocp.solve arguments) and
    ("map", fn, argument tuples) until told to stop."""
    pin_blas_threads()
    ignore_sigint()
    from . import make_ocp

    ocp = make_ocp(*ocp_args[:5], **ocp_args[5])
    import_module("drake_homogame.homotopy.planner")  # now, not in a tick: the planner maps agents here
    conn.send("ready")
    while True:
        task = conn.recv()
        if task is None:
            return
        if task[0] == "map":
            conn.send([task[1](*args) for args in task[2]])
        else:  # ("solve", fn, tasks): a lane
            conn.send([_solve(ocp, task[1], t) for t in task[2]])


def _solve(ocp, fn, task: tuple):
    return ocp.solve(*task) if fn is None else fn(ocp, *task)


READY_TIMEOUT = 120.0  # s for a worker to start (import Drake, build the OCP)


class CandidateSolver:
    """``solve_in_order(tasks)`` = ``[ocp.solve(*t) for t in tasks]``, spread over processes;
    ``map`` for other per-item work (the planner's agents)."""

    def __init__(self, ocp, ocp_args: tuple, workers: int):
        self.ocp = ocp                  # the calling process's own instance
        self.ocp_args = ocp_args        # make_ocp(*ocp_args[:5], **ocp_args[5]) in each worker
        self.workers = max(0, int(workers))
        self._conns: list = []
        self._procs: list = []
        if self.workers:
            self._start()

    def _start(self) -> None:
        ctx = get_context("spawn")
        for _ in range(self.workers):
            parent, child = ctx.Pipe()
            proc = ctx.Process(target=_serve, args=(child, self.ocp_args), daemon=True)
            proc.start()
            self._conns.append(parent)
            self._procs.append(proc)
        for conn in list(self._conns):  # wait here, not in the first tick
            try:
                if not (conn.poll(READY_TIMEOUT) and conn.recv() == "ready"):
                    raise EOFError
            except (OSError, EOFError):
                self._drop(conn)

    @property
    def live_workers(self) -> int:
        return len(self._conns)

    def _deal(self, kind: str, fn, items: list):
        """Send worker w (1, 2, ...) its lane ``items[w::lanes]``; returns ``lanes`` and the
        (w, connection) pairs sent. A lane not sent (no such worker, or it died) is this
        process's to do."""
        lanes = len(self._conns) + 1
        sent = []
        for w, conn in enumerate(list(self._conns), start=1):
            if w < len(items):
                try:
                    conn.send((kind, fn, items[w::lanes]))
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
        function), over the lanes; None for a task k with ``skip(k, results[:k])`` true,
        decided in index order as if the tasks were solved one after the other."""
        lanes, sent = self._deal("solve", fn, tasks)
        results: list = [None] * len(tasks)
        pending = {k for w, _ in sent for k in range(w, len(tasks), lanes)}
        decided = 0  # results[:decided] are in and the skip rule applied to them

        def decide():
            nonlocal decided
            while decided < len(tasks) and decided not in pending and results[decided] is not None:
                if skip is not None and skip(decided, results[:decided]):
                    results[decided] = None
                decided += 1

        for k in range(len(tasks)):
            if k in pending:
                continue  # a worker's (or, if the worker dies, solved in _gather)
            decide()
            if decided == k and skip is not None and skip(k, results[:k]):
                decided += 1  # known before it starts: not solved
                continue
            results[k] = _solve(self.ocp, fn, tasks[k])
        self._gather(results, lanes, sent, tasks, lambda t: _solve(self.ocp, fn, t))
        pending.clear()
        decide()
        return results

    def map(self, fn, arg_tuples: list) -> list:
        """``[fn(*a) for a in arg_tuples]``, over the same lanes (``fn`` a module-level
        function; the homotopy planner's per-agent Algorithm 1)."""
        arg_tuples = list(arg_tuples)
        lanes, sent = self._deal("map", fn, arg_tuples)
        results: list = [None] * len(arg_tuples)
        theirs = {k for w, _ in sent for k in range(w, len(arg_tuples), lanes)}
        for k, a in enumerate(arg_tuples):
            if k not in theirs:
                results[k] = fn(*a)
        self._gather(results, lanes, sent, arg_tuples, lambda a: fn(*a))
        return results

    def _drop(self, conn) -> None:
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
        self._conns, self._procs = [], []

    def __getstate__(self):  # a pickled copy gets no processes
        return {"ocp": self.ocp, "ocp_args": self.ocp_args, "workers": 0,
                "_conns": [], "_procs": []}
