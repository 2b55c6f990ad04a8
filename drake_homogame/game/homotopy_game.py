"""The homotopy-guided potential game (paper eq. potential_nom, lambda_penalty), one MPC tick.

For every candidate of Pi_top (this tick's plan):

1. time-indexed references tau^i from each agent's candidate path (``references``);
2. the OCP with the homotopy-enforcing constraints g_h^{ij} for every ordered pair;
3. its cost Phi_h plus the switching penalty lambda = lambda_pen * #{i : H_p^i is the class of
   agent i in some candidate of Pi_top, and this candidate's class H_c^i != H_p^i}, with H_p
   the joint class selected at the previous tick.

The cheapest feasible candidate is applied (its u_0). A candidate whose penalty alone is at
least the best cost of the candidates before it is not solved (Phi_h >= 0: it cannot win);
with worker processes it may be solved before that is known, and is then dropped, so which
candidates count does not depend on ``game.parallel_candidates``
(``parallel.CandidateSolver``). Each candidate is warm-started from last tick's solution of
the same joint class when there is one, else from its references. With SQP-RTI a candidate that failed keeps its last iterate, and its class
continues from it at the next tick with ``game.rti_retry_steps`` QP steps (iterating across
ticks, instead of restarting every tick; after a tick where every candidate failed too). Infeasible candidates are skipped; if all fail, the
MPC falls back (``mpc.fallback_tick``).
"""

from __future__ import annotations

import time

import numpy as np

from ..config import Scenario
from ..references import time_indexed_reference
from .parallel import CandidateSolver
from .mpc import Packer, PlanMemory, fallback_tick, shifted_guess, success_tick
from . import make_ocp


def switching_penalty(candidate_class: np.ndarray, previous_class: np.ndarray | None,
                      available: list[set], lambda_pen: float) -> float:
    """lambda of eq. (lambda_penalty): lambda_pen per agent that leaves a still-available class."""
    if previous_class is None:
        return 0.0
    n = 0
    for i, (c, p) in enumerate(zip(candidate_class, previous_class)):
        if tuple(p) in available[i] and tuple(c) != tuple(p):
            n += 1
    return n * lambda_pen


def candidate_references(x: np.ndarray, paths, control) -> np.ndarray:
    """tau (N, T+1, 2) along each agent's candidate path (points) from its progress."""
    return np.stack([time_indexed_reference(points, x[i], control.v_ref, control.dt, control.horizon)
                     for i, points in enumerate(paths)])


def solve_candidate(ocp, control, x: np.ndarray, paths, cached, steps: tuple):
    """One candidate from start to end, a lane's unit of work: its references, the warm start
    (``cached`` = (states, commands, ticks since): that plan shifted; None: from the
    references) and the OCP solve (``steps``: () or (max_steps,), SQP-RTI)."""
    refs = candidate_references(x, paths, control)
    if cached is not None:
        warm = shifted_guess(*cached[:2], x, cached[2], control.dt)
    else:
        warm = ocp.guess_from_references(x, refs)
    return ocp.solve(x, refs, *warm, *steps)


SKIPPED = 1  # status of a candidate not solved: its penalty alone exceeds the best cost


class HomotopyGame:
    """Solves the potential game for each candidate of Pi_top and keeps the cheapest."""

    needs_plan = True
    cumulative_fields = ("failures", "class_switches")

    def __init__(self, scenario: Scenario):
        self.scenario = scenario
        N = self.num_agents = scenario.num_agents
        T = self.horizon = scenario.control.horizon
        self.K = K = scenario.prefilter.top_k
        h = scenario.homotopy
        self.separation = h.beta_o * h.r_o  # the margin beta_o r_o of g_h
        ocp_args = (N, scenario.control, scenario.limits, scenario.weights, scenario.game,
                    {"coupling": "homotopy", "beta_r": self.separation, "epsilon": h.epsilon})
        self.ocp = make_ocp(*ocp_args[:5], **ocp_args[5])
        self.solver = CandidateSolver(self.ocp, ocp_args, scenario.game.parallel_candidates)
        C = N - 1  # codes per agent (scenarios have at least 2 agents)
        self._packer = Packer({
            **PlanMemory.shapes(N, T),
            "has_previous": (1,), "previous_class": (N, C),
            "cache_age": (1,), "cache_valid": (K,), "cache_class": (K, N, C),
            "cache_states": (K, N, T + 1, 3), "cache_commands": (K, N, T, 2),
            "cache_failed": (K,),
        })
        # SQP-RTI iterates across ticks: a candidate that failed keeps its last iterate, and
        # its class gets game.rti_retry_steps QP steps from it at the next tick.
        self.retry_steps = scenario.game.rti_retry_steps if scenario.game.solver == "sqp-rti" else 0
        self.memory_size = self._packer.size
        names = scenario.agent_names
        # The selected joint class: the code (CW -1, S 0, CCW +1) of agent i w.r.t. agent j,
        # NaN on a fallback tick. Others are in index order, as in HomotopyPath.others.
        self.class_fields = tuple(f"class_{names[i]}_{names[j]}"
                                  for i in range(N) for j in range(N) if j != i)
        self.diagnostic_fields = (
            "planner_ms", "prefilter_ms", "game_ms", "total_ms", "status", "solved", "failures",
            "class_switches", "selected", "feasible", "num_valid",
            *[f"cost_{k}" for k in range(K)], *[f"penalty_{k}" for k in range(K)],
            *[f"status_{k}" for k in range(K)], *self.class_fields)

    def initial_memory(self) -> np.ndarray:
        empty = PlanMemory.empty(self.num_agents, self.horizon)
        return self._packer.pack(**empty.as_arrays())

    def references(self, x: np.ndarray, candidate) -> np.ndarray:
        """tau (N, T+1, 2) along the candidate's paths from each agent's progress."""
        return candidate_references(x, [p.points for p in candidate.paths], self.scenario.control)

    def candidate_class(self, candidate) -> np.ndarray:
        """The joint class as an (N, N-1) array of codes."""
        return np.array([p.codes for p in candidate.paths], dtype=float)

    def _cache(self, classes, solutions, iterates) -> dict:
        """This tick's plan per joint class (warm starts for the next tick): the solutions, and
        with SQP-RTI the last iterates of failed candidates (``cache_failed``)."""
        N, T, K = self.num_agents, self.horizon, self.K
        cache = {"cache_age": [0.0], "cache_valid": np.zeros(K), "cache_failed": np.zeros(K),
                 "cache_class": np.zeros((K, N, N - 1)), "cache_states": np.zeros((K, N, T + 1, 3)),
                 "cache_commands": np.zeros((K, N, T, 2))}
        for k, (sol, it) in enumerate(zip(solutions, iterates)):
            if sol is not None or it is not None:
                cache["cache_valid"][k] = 1.0
                cache["cache_failed"][k] = float(sol is None)
                cache["cache_class"][k] = classes[k]
                cache["cache_states"][k] = (sol or it).states
                cache["cache_commands"][k] = (sol or it).commands
        return cache

    def step(self, x: np.ndarray, memory: np.ndarray, plan):
        s = self.scenario
        K = self.K
        m = self._packer.unpack(memory)
        previous = PlanMemory.from_arrays(m)
        previous_class = m["previous_class"] if m["has_previous"][0] > 0.5 else None
        candidates = list(plan.top)[:K] if plan is not None else []
        classes = [self.candidate_class(c) for c in candidates]
        available = [{tuple(cl[i]) for cl in classes} for i in range(self.num_agents)]
        cache_age = int(round(m["cache_age"][0]))

        costs = np.full(K, np.inf)
        penalties = np.zeros(K)
        statuses = np.zeros(K)
        solutions = [None] * K
        iterates = [None] * K  # last iterates of failed candidates (SQP-RTI retry)
        tasks = []
        for k, (cand, cls) in enumerate(zip(candidates, classes)):
            penalties[k] = switching_penalty(cls, previous_class, available, s.homotopy.lambda_pen)
            cached, retry = None, ()
            for slot in np.flatnonzero(m["cache_valid"] > 0.5):
                if np.array_equal(m["cache_class"][slot], cls):
                    cached = (m["cache_states"][slot], m["cache_commands"][slot], cache_age + 1)
                    if m["cache_failed"][slot] > 0.5:
                        retry = (self.retry_steps,)  # continue the failed iterate
                    break
            tasks.append((s.control, x, tuple(p.points for p in cand.paths), cached, retry))

        def cannot_win(k, earlier):
            """Phi_h >= 0: its penalty alone is at least the best cost of the candidates before it."""
            best = min((sol.cost + penalties[j] for j, sol in enumerate(earlier)
                        if sol is not None and sol.success), default=np.inf)
            return penalties[k] >= best

        start = time.perf_counter()
        results = self.solver.solve_in_order(tasks, solve_candidate, cannot_win)
        game_time = time.perf_counter() - start
        for k, sol in enumerate(results):
            if sol is None:
                statuses[k] = SKIPPED
                continue
            statuses[k] = sol.status
            if sol.success:
                solutions[k] = sol
                costs[k] = sol.cost + penalties[k]
            elif self.retry_steps and np.all(np.isfinite(sol.states)):
                iterates[k] = sol
        feasible = int(np.isfinite(costs).sum())
        diag = {"planner_ms": plan.planner_ms if plan is not None else 0.0,
                "prefilter_ms": plan.prefilter_ms if plan is not None else 0.0,
                "game_ms": 1e3 * game_time, "num_valid": float(plan.num_valid if plan else 0),
                "feasible": float(feasible),
                **{f"cost_{k}": float(costs[k]) for k in range(K)},
                **{f"penalty_{k}": float(penalties[k]) for k in range(K)},
                **{f"status_{k}": float(statuses[k]) for k in range(K)}}

        if feasible == 0:
            tick = fallback_tick(previous, s.limits, None, x, s.control.dt, self.separation,
                                 s.game.replay_tolerance, s.game_driven())
            m_new = dict(m, **tick.memory.as_arrays())
            if any(it is not None for it in iterates):
                # SQP-RTI: the next tick continues from this tick's iterates, not last success's
                m_new.update(self._cache(classes, solutions, iterates))
            else:
                m_new["cache_age"] = [cache_age + 1]
            diag.update(status=float(statuses[0]) if candidates else 0.0, solved=0.0,
                        failures=1.0, class_switches=0.0, selected=-1.0,
                        **dict.fromkeys(self.class_fields, np.nan))
            return tick.command, self._packer.pack(**m_new), diag

        best = int(np.argmin(costs))
        tick = success_tick(solutions[best])
        selected = classes[best]
        switches = 0 if previous_class is None else int(
            sum(tuple(a) != tuple(b) for a, b in zip(selected, previous_class)))
        memory = self._packer.pack(
            **tick.memory.as_arrays(), has_previous=[1.0], previous_class=selected,
            **self._cache(classes, solutions, iterates))
        diag.update(status=float(statuses[best]), solved=1.0, failures=0.0,
                    class_switches=float(switches), selected=float(best),
                    **dict(zip(self.class_fields, selected.reshape(-1).astype(float))))
        return tick.command, memory, diag
