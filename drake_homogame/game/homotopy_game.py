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
(``parallel.CandidateSolver``). With a worker, the free candidate, whose task needs no plan,
goes to it before the planner runs (``start_ahead``, called by the MPC system at the same
instant), and a candidate is scored by arrival where it is solved (``arrival_score_parts``).
Each candidate is warm-started from last tick's solution of
the same joint class (``same_class``) when there is one, else from the nearest class's plan
(``homotopy.nearest_warm_start``), else from its references. With SQP-RTI a candidate that
failed keeps its last iterate, and its class continues from it at the next tick with
``game.rti_retry_steps`` QP steps (iterating across ticks, instead of restarting every tick;
after a tick where every candidate failed too). Infeasible candidates are skipped; if all
fail, the MPC falls back (``mpc.fallback_tick``).
"""

from __future__ import annotations

import dataclasses as dc
import time
from typing import NamedTuple

import numpy as np
from scipy import sparse
from scipy.sparse.csgraph import connected_components

from .. import interrupt
from ..config import Scenario
from ..references import time_indexed_reference
from .parallel import CandidateSolver
from ..homotopy.signatures import ABSENT, winding_codes
from ..references import arc_lengths, path_progress, points_at_arc_length
from ..prediction import Roles
from ..dynamics import wrap_angle
from .mpc import (Packer, PlanMemory, brake_command, escape_commands, fallback_tick, first_control_box,
                  obstacle_margin, shifted_guess, solve_warm_then_cold, success_tick)
from . import make_ocp


def pairs_the_other_way(a, b, axis=None):
    """How many pairs two classes (codes per other agent, ABSENT where that agent is outside
    the neighbourhood; broadcast) code the other way, over ``axis``: a pair absent from
    either does not count."""
    a, b = np.asarray(a), np.asarray(b)
    return np.count_nonzero((a != b) & (a != ABSENT) & (b != ABSENT), axis=axis)


def same_class(a, b) -> bool:
    """Whether two classes of one agent agree (``pairs_the_other_way``: none)."""
    return bool(pairs_the_other_way(a, b) == 0)


def switching_penalty(candidate_class: np.ndarray, previous_class: np.ndarray | None,
                      available: list[set], lambda_pen: float) -> float:
    """lambda of eq. (lambda_penalty): lambda_pen per agent that leaves a still-available class
    (``same_class``: with local classes, a pair absent in either the previous or the new class
    neither makes a switch nor makes the previous class unavailable)."""
    if previous_class is None:
        return 0.0
    n = 0
    for i, (c, p) in enumerate(zip(candidate_class, previous_class)):
        if any(same_class(p, a) for a in available[i]) and not same_class(c, p):
            n += 1
    return n * lambda_pen


def path_left(points: np.ndarray, position: np.ndarray) -> float:
    """Arc length [m] of a candidate path (its points) beyond ``position``'s progress along it."""
    s = arc_lengths(points)
    return float(s[-1] - path_progress(points, position, s))


def plan_ends(states: np.ndarray, paths) -> list:
    """Per agent, its candidate path's (points) ``arc_lengths`` and the progress along it of
    the plan's end (N, T+1, 3): what ``arrival_times`` and ``conflict_delay`` continue from."""
    ends = []
    for X, points in zip(states, paths):
        s = arc_lengths(points)
        ends.append((s, path_progress(points, X[-1, :2], s)))
    return ends


def arrival_times(states: np.ndarray, paths, goals: np.ndarray, control, goal_tolerance: float,
                  ends=None) -> np.ndarray:
    """Estimated arrival time [s] per agent of a solved candidate (``homotopy.selection:
    arrival``): the first step k of the plan (N, T+1, 3) within ``goal_tolerance`` of the goal,
    k dt; else the horizon T dt plus the rest of the agent's candidate path (``paths``, the
    points) from the plan's end at v_ref. So a detour pays for its length, and a short path
    for the wait it needs, in the same unit. ``ends``: ``plan_ends`` if the caller has it."""
    T, dt = states.shape[1] - 1, control.dt
    ends = plan_ends(states, paths) if ends is None else ends
    out = np.empty(len(states))
    for i, (X, (s, s0)) in enumerate(zip(states, ends)):
        at_goal = np.flatnonzero(np.hypot(*(X[:, :2] - goals[i]).T) <= goal_tolerance)
        if at_goal.size:
            out[i] = at_goal[0] * dt
        else:
            out[i] = T * dt + max(float(s[-1] - s0), 0.0) / control.v_ref
    return out


CONFLICT_STEP = 0.2  # s: sampling of the agents' continuations past the horizon (``conflict_delay``)
CONFLICT_WINDOW = 20.0  # s past the horizon that the continuations are followed for
CONFLICT_SAMPLES = int(round(CONFLICT_WINDOW / CONFLICT_STEP))  # steps of a continuation


def continuation_times(control) -> np.ndarray:
    """Times [s] from now of the samples of the continuations past the horizon
    (``conflict_delay``): the horizon's end, then every CONFLICT_STEP for CONFLICT_WINDOW."""
    return control.horizon * control.dt + CONFLICT_STEP * np.arange(CONFLICT_SAMPLES + 1)


def conflict_delay(states: np.ndarray, paths, control, margin: float, min_group: int,
                   obstacles: np.ndarray | None = None, ends=None) -> float:
    """Seconds, summed over the pairs of agents, that the crossings of a candidate's
    continuations past the horizon are estimated to cost (``homotopy.conflict_delay``): each
    agent continues from its plan's end along the rest of its candidate path at v_ref (at
    its goal once there, as in ``arrival_times``); a pair whose continuations come closer than
    ``margin`` loses (margin - closest) / v_ref, the time one of the two needs to let the
    other by, if the agents linked by such crossings number ``min_group`` or more (fewer are
    left to the game, which resolves a crossing of two or three within the horizon). The
    plan itself keeps the margin, its continuation does not: without this, straight lines
    that all cross in the middle a few seconds past the horizon score as free flow, and a
    joint class that passes round them as a detour.

    ``obstacles`` (O, len(continuation_times), 2): the predicted agents there (standing after
    ``prediction.hold_after``). A continuation closer than ``margin`` to one loses the same,
    whatever the group: they do not yield, and a straight line through a person standing on
    it is no free flow (the free candidate's, which then won tick after tick over the class
    that goes round them, while its plan stood; issue 16)."""
    N = len(states)
    against = obstacles is not None and len(obstacles) > 0
    if N < min_group and not against:
        return 0.0
    ends = plan_ends(states, paths) if ends is None else ends  # (``arrival_times``'s)
    along = control.v_ref * CONFLICT_STEP * np.arange(CONFLICT_SAMPLES + 1)
    c = np.stack([points_at_arc_length(points, s0 + along, s) for points, (s, s0) in zip(paths, ends)])
    delay = 0.0
    if against:
        closest = np.linalg.norm(c[:, None] - np.asarray(obstacles, float)[None], axis=-1).min(axis=2)
        delay += float(np.sum(np.maximum(margin - closest, 0.0)))
    if N < min_group:
        return delay / control.v_ref
    i, j = np.triu_indices(N, 1)
    short = margin - np.linalg.norm(c[i] - c[j], axis=-1).min(axis=1)
    crossing = short > 0.0
    if np.count_nonzero(crossing) < min_group - 1:
        return delay / control.v_ref
    links = sparse.coo_matrix((np.ones(crossing.sum()), (i[crossing], j[crossing])), shape=(N, N))
    _, group = connected_components(links, directed=False)
    size = np.bincount(group)[group]
    counted = crossing & (size[i] >= min_group)
    return (delay + float(np.sum(short[counted]))) / control.v_ref


def arrival_lower_bound(x: np.ndarray, paths, goals: np.ndarray, control, limits,
                        goal_tolerance: float) -> float:
    """A lower bound of the summed ``arrival_times`` of a candidate (``paths``: its points per
    agent) from ``x``: an agent that can reach its goal within the horizon needs at least
    (distance - tolerance) / v_max; one that cannot counts T dt plus what is left of its path
    after advancing v_max T dt along it, at v_ref. (Sound as long as a plan does not advance
    along its path faster than v_max, i.e. does not cut the path's corners by much.) So a
    detour is not solved while the candidates before it reach the goals as soon as its own
    free flow would."""
    horizon, reach = control.horizon * control.dt, limits.v_max * control.horizon * control.dt
    total = 0.0
    for i, points in enumerate(paths):
        d = max(float(np.hypot(*(goals[i] - x[i, :2]))) - goal_tolerance, 0.0)
        if d <= reach:
            total += d / limits.v_max
        else:
            total += horizon + max(path_left(points, x[i, :2]) - reach, 0.0) / control.v_ref
    return total


class ArrivalScoring(NamedTuple):
    """What scoring a solved candidate by arrival needs besides it (``arrival_score_parts``):
    the players' goals, the goal tolerance, whether ``homotopy.conflict_delay`` counts, its
    margin and group size, and the predicted agents past the horizon (None: there are none)."""

    goals: np.ndarray
    goal_tolerance: float
    conflict: bool
    margin: float
    min_group: int
    beyond: np.ndarray | None


def arrival_score_parts(states: np.ndarray, intrusion: float, paths, control, scoring: ArrivalScoring) -> tuple:
    """A solved candidate's arrival score (``homotopy.selection: arrival``) but its switching
    penalty: its summed ``arrival_times``, INTRUSION_SECONDS times its intrusion into the
    predicted agents' margins, and its ``conflict_delay`` (None: off), added up by
    ``HomotopyGame.step`` in that order round the penalty. Computed where the candidate is
    solved (``solve_candidate``), so a worker scores its own."""
    ends = plan_ends(states, paths)
    arrival = float(np.sum(arrival_times(states, paths, scoring.goals, control, scoring.goal_tolerance, ends)))
    conflict = (conflict_delay(states, paths, control, scoring.margin, scoring.min_group, scoring.beyond, ends)
                if scoring.conflict else None)
    return arrival, INTRUSION_SECONDS * intrusion, conflict


def candidate_references(x: np.ndarray, paths, control) -> np.ndarray:
    """tau (N, T+1, 2) along each agent's candidate path (points) from its progress."""
    return np.stack([time_indexed_reference(points, x[i], control.v_ref, control.dt, control.horizon)
                     for i, points in enumerate(paths)])


def solve_candidate(ocp, control, x: np.ndarray, paths, cached, steps: tuple, free: bool = False,
                    obstacles=None, retry: bool = True, patient: bool = False, absent=None,
                    first_control=None, scoring: ArrivalScoring | None = None):
    """One candidate from start to end, a worker's unit of work: its references, the warm start
    (``cached`` = (states, commands, ticks since): that plan shifted; None: from the
    references) and the OCP solve (``steps``: () or (max_steps,), SQP-RTI), retried from the
    references when the warm-started solve fails, as the baseline game does
    (``mpc.solve_warm_then_cold``; ``retry`` False: not). ``free``: the free candidate, solved
    with the baseline's distance constraints (``ocp.distance_variant``) instead of g_h;
    ``obstacles``: the predicted agents' positions; ``absent``: the pairs without g_h (local
    classes, ``HomotopyGame.absent_pairs``); ``first_control``: u_0's box
    (``mpc.first_control_box``); ``scoring``: a solved candidate's ``score_parts``
    (``arrival_score_parts``), None: not scored here."""
    if free:
        ocp = ocp.distance_variant
    refs = candidate_references(x, paths, control)
    warm = shifted_guess(*cached[:2], x, cached[2], control.dt) if cached is not None else None
    sol = solve_warm_then_cold(ocp, x, refs, warm, steps, obstacles, retry, patient, absent, first_control)
    if scoring is None or not sol.success:
        return sol
    return dc.replace(sol, score_parts=arrival_score_parts(sol.states, sol.intrusion, paths, control, scoring))


SKIPPED = 1  # status of a candidate not solved: its penalty alone exceeds the best cost
INTRUSION_SECONDS = 100.0  # s/m: a plan's intrusion into a predicted agent's margin, in the arrival score
STALL_SPEED = 0.05  # m/s: a player slower than this stands still (the free candidate's deadlock watch)
JAM_SPEED = 0.1  # m/s: a free plan whose players short of their goals average less is a jam
WAIT_PATIENCE = 2.0  # the deadlock watch waits this many times longer for a robot whose plan drives on
ALIGNED = np.radians(15.0)  # homotopy.goal_turn: facing the goal within this, the game drives
ROUNDABOUT_HUB = 0.3  # m: a jammed player this close to the jam's centre waits instead of circulating
ROUNDABOUT_EXIT = 0.3  # rad: a circulating player this short of its goal's bearing leaves for its goal
ROUNDABOUT_MAX_SWEEP = 1.5 * np.pi  # rad: a player whose goal is further round goes straight for it


class HomotopyGame:
    """Solves the potential game for each candidate of Pi_top and keeps the cheapest."""

    needs_plan = True
    cumulative_fields = ("failures", "class_switches", "goal_turns", "roundabout_ticks")

    def __init__(self, scenario: Scenario):
        self.scenario = scenario
        N = self.num_agents = scenario.num_agents
        T = self.horizon = scenario.control.horizon
        # players (decision variables; the planner plans for them) and predicted agents (data)
        self.roles = roles = Roles.of(scenario)
        P = self.num_players = len(roles.players)
        self._driven = np.array(scenario.game_driven())[roles.players]
        self.K = K = scenario.prefilter.top_k
        # slot K: the free candidate (homotopy.free_candidate), after the K of Pi_top
        self.free = scenario.homotopy.free_candidate
        S = self.slots = K + int(self.free)
        self.goals = np.array([scenario.agents[n].goal for n in roles.players], dtype=float)
        # the free candidate's paths: the baseline game's straight lines, start to goal
        self.straight_paths = tuple(np.array([scenario.agents[n].start[:2], scenario.agents[n].goal],
                                             dtype=float) for n in roles.players)
        h = scenario.homotopy
        self.separation = h.beta_o * h.r_o  # the margin beta_o r_o of g_h
        ocp_args = (P, scenario.control, scenario.limits, scenario.weights, scenario.game,
                    {"coupling": "homotopy", "beta_r": self.separation, "epsilon": h.epsilon,
                     "with_distance": self.free, "obstacles": len(roles.predicted),
                     "obstacle_margin": obstacle_margin(scenario)})
        self.ocp = make_ocp(*ocp_args[:5], **ocp_args[5])
        # with a free candidate, the worker holds it while the planner plans: the planner
        # plans in this process (``start_ahead``)
        self.solver = CandidateSolver(self.ocp, ocp_args, scenario.game.parallel_candidates, plans=not self.free)
        C = N - 1  # codes per agent (scenarios have at least 2 agents)
        self._packer = Packer({
            **PlanMemory.shapes(P, T),
            "has_previous": (1,), "previous_class": (P, C), "previous_free": (1,),
            # deadlock watch on the free candidate: where the players were, how long each has
            # stood still short of its goal, how long the free candidate stays out, and whether
            # it was applied as a candidate at the last tick, and the players it caught standing
            "last_positions": (P, 2), "stalled_for": (P,), "free_blocked": (1,), "watch_valid": (1,),
            "free_applied": (1,), "goal_turn_for": (P,), "caught": (P,),
            # homotopy.roundabout: its centre, the players still circulating, how long it has run
            "roundabout_centre": (2,), "roundabout_lane": (1,), "roundabout_on": (P,),
            "roundabout_time": (1,),
            "cache_age": (1,), "cache_valid": (S,), "cache_class": (S, P, C),
            "cache_states": (S, P, T + 1, 3), "cache_commands": (S, P, T, 2),
            "cache_failed": (S,),
        })
        # SQP-RTI iterates across ticks: a candidate that failed keeps its last iterate, and
        # its class gets game.rti_retry_steps QP steps from it at the next tick.
        self.retry_steps = scenario.game.rti_retry_steps if scenario.game.solver == "sqp-rti" else 0
        self.memory_size = self._packer.size
        names = scenario.agent_names
        # The selected joint class: the code (CW -1, S 0, CCW +1) of agent i w.r.t. agent j,
        # NaN on a fallback tick or for j outside i's neighbourhood. Others in index order.
        self.class_fields = tuple(f"class_{names[i]}_{names[j]}"
                                  for i in roles.players for j in range(N) if j != i)
        self.diagnostic_fields = (
            "planner_ms", "prefilter_ms", "game_ms", "total_ms", "status", "solved", "failures",
            "class_switches", "goal_turns", "roundabout_ticks", "selected", "feasible", "num_valid",
            *[f"cost_{k}" for k in range(S)], *[f"penalty_{k}" for k in range(S)],
            *[f"status_{k}" for k in range(S)], *self.class_fields)

    def initial_memory(self) -> np.ndarray:
        empty = PlanMemory.empty(self.num_players, self.horizon)
        return self._packer.pack(**empty.as_arrays())

    def plan_memory(self, memory: np.ndarray) -> PlanMemory:
        """The players' last applied plan held in ``memory`` (``mpc.plan_from_next_tick``)."""
        return PlanMemory.from_arrays(self._packer.unpack(memory))

    def references(self, x: np.ndarray, candidate) -> np.ndarray:
        """tau (P, T+1, 2) along the candidate's paths from each player's progress (``x``: the
        players' states)."""
        return candidate_references(x, [p.points for p in candidate.paths], self.scenario.control)

    def candidate_class(self, candidate) -> np.ndarray:
        """The joint class as a (P, N-1) array of codes, the others in index order; ABSENT
        for an agent outside the player's neighbourhood (local classes)."""
        N = self.num_agents
        out = np.full((len(candidate.paths), N - 1), float(ABSENT))
        for row, p in zip(out, candidate.paths):
            column = {j: n for n, j in enumerate(j for j in range(N) if j != p.agent)}
            row[[column[j] for j in p.others]] = p.codes
        return out

    def absent_pairs(self, candidate):
        """``ocp.solve``'s ``absent`` for a candidate: (players (P, P), predicted agents
        (P, O)) bool, True where the second is outside the first's neighbourhood; None when
        every neighbourhood holds every agent."""
        players, predicted = self.roles.players, self.roles.predicted
        if all(len(p.others) == self.num_agents - 1 for p in candidate.paths):
            return None
        seen = [set(p.others) for p in candidate.paths]
        pairs = np.array([[a != b and players[b] not in seen[a] for b in range(len(players))]
                          for a in range(len(players))], bool)
        obstacles = np.array([[o not in s for o in predicted] for s in seen], bool).reshape(len(players), -1)
        return pairs, obstacles

    def realized_class(self, states: np.ndarray, x: np.ndarray, seen) -> np.ndarray:
        """The class (P, N-1) a plan of the players realizes: per player, the codes of its
        planned positions then the straight line to its goal, w.r.t. where its planner placed
        the others (``seen`` (N, N, 2), the plan's; None: where they are now, ``x``)."""
        N = self.num_agents
        out = np.zeros((self.num_players, N - 1))
        for i, n in enumerate(self.roles.players):
            others = [j for j in range(N) if j != n]
            points = x[others, :2] if seen is None else np.asarray(seen)[n, others]
            out[i] = winding_codes(np.vstack([states[i, :, :2], self.goals[i]]), points)
        return out

    def _cache(self, classes, solutions, iterates) -> dict:
        """This tick's plan per slot (warm starts for the next tick): the solutions, and with
        SQP-RTI the last iterates of failed candidates (``cache_failed``). A slot below K is
        found again by its class, the free candidate's (K) by its slot."""
        P, T, S = self.num_players, self.horizon, self.slots
        cache = {"cache_age": [0.0], "cache_valid": np.zeros(S), "cache_failed": np.zeros(S),
                 "cache_class": np.zeros((S, P, self.num_agents - 1)),
                 "cache_states": np.zeros((S, P, T + 1, 3)), "cache_commands": np.zeros((S, P, T, 2))}
        for k, (sol, it) in enumerate(zip(solutions, iterates)):
            if sol is not None or it is not None:
                cache["cache_valid"][k] = 1.0
                cache["cache_failed"][k] = float(sol is None)
                if classes[k] is not None:
                    cache["cache_class"][k] = classes[k]
                cache["cache_states"][k] = (sol or it).states
                cache["cache_commands"][k] = (sol or it).commands
        return cache

    def _cached(self, m: dict, slot: int, cls, cache_age: int):
        """The warm start for ``slot`` (class ``cls``; None: the free candidate, its own
        slot): (states, commands, ticks since), the SQP-RTI retry steps, and whether it is
        another class's plan; (None, (), False) if none. A class's own plan is that of a
        cached class ``same_class`` as it for every player (local classes: one that leaves
        out pairs the other has is the same class; at N = 12 such a failed iterate, taken as
        another class's plan, failed 23 times in 23 after 7.1 QPs each), a solved one first;
        a failed iterate gets the retry steps. A class with no plan of its own
        (``homotopy.nearest_warm_start``): the plan of the cached class with the fewest pairs
        coded the other way, without retry steps."""
        valid = np.flatnonzero(m["cache_valid"] > 0.5)
        if cls is None:
            own = valid[valid == slot]
        else:
            valid = valid[valid < self.K]
            other = pairs_the_other_way(m["cache_class"][valid], cls, axis=(1, 2))
            own = valid[other == 0]
            own = own[np.argsort(m["cache_failed"][own] > 0.5, kind="stable")]  # solved first
        if own.size:
            k = own[0]
            retry = (self.retry_steps,) if m["cache_failed"][k] > 0.5 else ()
            return (m["cache_states"][k], m["cache_commands"][k], cache_age + 1), retry, False
        if cls is not None and self.scenario.homotopy.nearest_warm_start and valid.size:
            k = valid[int(np.argmin(other))]
            return (m["cache_states"][k], m["cache_commands"][k], cache_age + 1), (), True
        return None, (), False

    def _watch(self, x: np.ndarray, m: dict) -> dict:
        """The deadlock watch: while the free candidate is applied, a player short of its goal
        that moved less than STALL_SPEED this tick has stood still one dt longer if its
        applied plan keeps it standing (it moves less than JAM_SPEED on average over the
        horizon), dt / WAIT_PATIENCE if the plan drives on (most such waits end by themselves:
        handing them to a class cost time; a jam round a person standing in the crossing
        plans to drive on every tick and never does); once one has
        stood ``homotopy.stall_time``, the free candidate stays out for as long again, so a
        homotopy class breaks the deadlock (the baseline game's own, e.g. in
        diagrams/symmetric_crossing.yaml). Ticks under a homotopy class or a fallback do not
        count, so the free candidate comes back after ``stall_time`` even if no class does."""
        dt, stall = self.scenario.control.dt, self.scenario.homotopy.stall_time
        away = self._short_of_goals(x)
        was_free = m["free_applied"][0] > 0.5
        stalled = np.zeros(len(x))
        if m["watch_valid"][0] > 0.5 and was_free:
            plan = m["states"]  # the free plan applied at the last tick
            stands = self._plan_travel(plan, plan[:, 0, :2]) < self._jam_travel
            rate = np.where(stands, 1.0, 1.0 / WAIT_PATIENCE)
            stalled = np.where(self._stood_still(x, m) & away, m["stalled_for"] + rate * dt, 0.0)
        blocked = max(float(m["free_blocked"][0]) - dt, 0.0)
        caught = m["caught"] if blocked > 0 else np.zeros(len(x))
        if was_free and stalled.max(initial=0.0) >= stall - 1e-9:
            caught = (stalled >= stall - 1e-9).astype(float)
            blocked, stalled = stall, np.zeros(len(x))
        return {"last_positions": x[:, :2].copy(), "stalled_for": stalled, "free_blocked": [blocked],
                "watch_valid": [1.0], "caught": caught}

    def _goal_turn(self, x: np.ndarray, m: dict, states: np.ndarray, paths):
        """``homotopy.goal_turn``: (P,) the players to turn in place toward where they are
        going this tick, their commands (P, 2), and the seconds each has stood facing more
        than ALIGNED away from it under a plan (``states`` (P, T+1, 3), the selected one)
        that stands too (moves less than STALL_SPEED over the horizon). Where it is going:
        its goal within reach (v_max T dt), else its reference at the horizon's end along the
        selected candidate's ``paths``."""
        s = self.scenario
        c, lim = s.control, s.limits
        plan_moves = np.hypot(*(states[:, -1, :2] - x[:, :2]).T)
        standing = (self._short_of_goals(x) & self._stood_still(x, m)
                    & (plan_moves < STALL_SPEED * c.horizon * c.dt))
        target = self.goals.copy()
        far = standing & (np.hypot(*(self.goals - x[:, :2]).T) > lim.v_max * c.horizon * c.dt)
        if np.any(far):
            target[far] = candidate_references(x, paths, c)[far, -1]
        delta = target - x[:, :2]
        error = wrap_angle(np.arctan2(delta[:, 1], delta[:, 0]) - x[:, 2])
        stuck = standing & (np.abs(error) > ALIGNED)
        stood = np.where(stuck, m["goal_turn_for"] + c.dt, 0.0) if s.homotopy.goal_turn else np.zeros(len(x))
        turning = stood >= s.homotopy.stall_time - 1e-9
        commands = brake_command(len(x), lim)
        commands[:, 1] = np.clip(error / c.dt, lim.omega_min, lim.omega_max)
        return turning, commands, stood

    def _stood_still(self, x: np.ndarray, m: dict) -> np.ndarray:
        """(P,) the players (states ``x``) that moved less than STALL_SPEED since the last
        tick (``m``'s positions; none without them): the deadlock watch's and the goal turn's."""
        if m["watch_valid"][0] <= 0.5:
            return np.zeros(len(x), bool)
        return np.hypot(*(x[:, :2] - m["last_positions"]).T) < STALL_SPEED * self.scenario.control.dt

    def _short_of_goals(self, x: np.ndarray) -> np.ndarray:
        """(P,) the players (states ``x``) farther from their goals than the goal tolerance."""
        return np.hypot(*(x[:, :2] - self.goals).T) > self.scenario.simulation.goal_tolerance

    def _jammed(self, states: np.ndarray, x: np.ndarray, caught=None) -> bool:
        """A plan of the players (P, T+1, 3) in which those short of their goals (of them,
        those the deadlock watch ``caught``, if any) move on average slower than JAM_SPEED
        over the horizon: the jam the deadlock watch caught."""
        away = self._short_of_goals(x)
        if caught is not None and np.any(away & (caught > 0.5)):
            away &= caught > 0.5
        if not np.any(away):
            return False
        return float(self._plan_travel(states, x[:, :2])[away].mean()) < self._jam_travel

    def _plan_travel(self, states: np.ndarray, start: np.ndarray) -> np.ndarray:
        """(P,) how far a plan (P, T+1, 3) takes each player from ``start`` (P, 2) by its end."""
        return np.hypot(*(states[:, -1, :2] - start).T)

    @property
    def _jam_travel(self) -> float:
        """A plan that takes a player less far than this (JAM_SPEED over the horizon) keeps it standing."""
        return JAM_SPEED * self.horizon * self.scenario.control.dt

    def _sweep_to_goals(self, x: np.ndarray, centre: np.ndarray) -> np.ndarray:
        """(P,) the angle [0, 2 pi) each player (states ``x``) still has to go counter-clockwise
        round ``centre`` to its goal's bearing."""
        rel, goal = x[:, :2] - centre, self.goals - centre
        return (np.arctan2(goal[:, 1], goal[:, 0]) - np.arctan2(rel[:, 1], rel[:, 0])) % (2 * np.pi)

    def _across(self, x: np.ndarray, centre: np.ndarray) -> np.ndarray:
        """(P,) the players (states ``x``) whose way to the goal leads inward, through the jam
        round ``centre``, and whose goal's bearing is more than ROUNDABOUT_EXIT and at most
        ROUNDABOUT_MAX_SWEEP round it counter-clockwise: those that circulate. The others
        leave it, for their goals."""
        inward = np.einsum("ij,ij->i", self.goals - x[:, :2], x[:, :2] - centre) < 0
        sweep = self._sweep_to_goals(x, centre)
        return inward & (sweep > ROUNDABOUT_EXIT) & (sweep <= ROUNDABOUT_MAX_SWEEP)

    def _start_roundabout(self, x: np.ndarray, jam: np.ndarray):
        """``homotopy.roundabout``: the memory of a roundabout round the jam the watch caught,
        whose free plan ``jam`` (P, T+1, 3) keeps players short of their goals standing: its
        centre is their mean position; each of them the game drives, farther than
        ROUNDABOUT_HUB from it, whose goal lies across it (``_across``) circulates, on a lane
        of their mean radius, or wider if their separations (beta_o r_o + 0.1 m each) need
        it. None if fewer than ``homotopy.roundabout_min`` would."""
        stands = self._short_of_goals(x) & (self._plan_travel(jam, x[:, :2]) < self._jam_travel)
        if np.count_nonzero(stands) < 2:
            return None
        centre = x[stands, :2].mean(axis=0)
        circulates = (stands & self._driven & (np.hypot(*(x[:, :2] - centre).T) >= ROUNDABOUT_HUB)
                      & self._across(x, centre))
        n = np.count_nonzero(circulates)  # n robots on a circle of radius L are 2 L sin(pi / n) apart
        if n < self.scenario.homotopy.roundabout_min:
            return None
        radius = np.hypot(*(x[circulates, :2] - centre).T)
        lane = max(float(radius.mean()), (self.separation + 0.1) / (2 * np.sin(np.pi / n)))
        return {"roundabout_centre": centre, "roundabout_lane": [lane],
                "roundabout_on": circulates.astype(float), "roundabout_time": [0.0]}

    def _roundabout_tick(self, x_all: np.ndarray, m: dict, velocities, plan):
        """One tick of the roundabout in ``m`` (``_start_roundabout``): every agent takes
        NH-ORCA's step, the circulating players counter-clockwise round the centre
        (``roundabout_velocities``) on its lane at v_ref, each until the way to its goal leads
        outward (``_across``); the others toward their goals. A topological convention: with
        every one keeping the centre on its left, a jam of robots that all want through its
        middle turns into a circulation. None once nobody circulates, or after
        ``homotopy.roundabout_time``: the game drives again, its deadlock watch reset."""
        from ..orca.nh_orca import roundabout_velocities

        s, P = self.scenario, self.num_players
        x = x_all[self.roles.players]
        centre = m["roundabout_centre"]
        circulating = ((m["roundabout_on"] > 0.5) & self._driven & self._across(x, centre)
                       & self._short_of_goals(x))
        elapsed = float(m["roundabout_time"][0]) + s.control.dt
        if not circulating.any() or elapsed > s.homotopy.roundabout_time + 1e-9:
            return None
        around = np.zeros(self.num_agents, bool)
        around[self.roles.players] = circulating
        lane = float(m["roundabout_lane"][0])
        commands = escape_commands(
            s, x_all, velocities, self.roles.players,
            lambda preferred: roundabout_velocities(x_all[:, :2], centre, around, s.control.v_ref, lane, preferred))
        commands = np.where(self._driven[:, None], commands, brake_command(P, s.limits))  # as fallback_tick
        S = self.slots
        memory = self._packer.pack(**dict(
            m, **PlanMemory.empty(P, self.horizon).as_arrays(), has_previous=[0.0],
            last_positions=x[:, :2].copy(), stalled_for=np.zeros(P), free_blocked=[0.0],
            watch_valid=[1.0], free_applied=[0.0], goal_turn_for=np.zeros(P),
            cache_valid=np.zeros(S), cache_age=[0.0],  # the plans from before the jam are no warm start
            roundabout_on=circulating.astype(float), roundabout_time=[elapsed]))
        unsolved = self._diagnostics(plan, 0.0, 0, np.full(S, np.inf), np.zeros(S), np.full(S, float(SKIPPED)))
        diag = {**unsolved, **self._unsolved(0.0, roundabout=True)}
        return self.roles.full_command(commands), memory, diag

    def _budgeted(self, classes, previous_class) -> list:
        """Pi_top's slots to solve this tick, in Pi_top's order: every one, or with
        ``homotopy.solve_budget`` B > 0 at most B, the previous tick's class first."""
        budget = self.scenario.homotopy.solve_budget
        if budget <= 0 or len(classes) <= budget:
            return list(range(len(classes)))
        incumbent = [k for k, c in enumerate(classes) if previous_class is not None
                     and same_class(c, previous_class)][:1]
        rest = [k for k in range(len(classes)) if k not in incumbent]
        return sorted(incumbent + rest[:budget - len(incumbent)])

    def _diagnostics(self, plan, game_ms: float, feasible: int, costs, penalties, statuses) -> dict:
        """A tick's planner and game timings and its candidates' scores (``diagnostic_fields``)."""
        S = self.slots
        return {"planner_ms": plan.planner_ms if plan is not None else 0.0,
                "prefilter_ms": plan.prefilter_ms if plan is not None else 0.0,
                "game_ms": game_ms, "num_valid": float(plan.num_valid if plan else 0),
                "feasible": float(feasible),
                **{f"cost_{k}": float(costs[k]) for k in range(S)},
                **{f"penalty_{k}": float(penalties[k]) for k in range(S)},
                **{f"status_{k}": float(statuses[k]) for k in range(S)}}

    def _unsolved(self, status: float, roundabout: bool) -> dict:
        """The rest of the diagnostics of a tick that applies no game solution (a fallback, or
        a roundabout's NH-ORCA step)."""
        return {"status": status, "solved": 0.0, "failures": 1.0, "class_switches": 0.0, "selected": -1.0,
                "goal_turns": 0.0, "roundabout_ticks": float(roundabout),
                **dict.fromkeys(self.class_fields, np.nan)}

    def _tick_inputs(self, x_all: np.ndarray, velocities, applied):
        """What every candidate's task shares: the predicted agents over the horizon
        (O, T+1, 2), u_0's box (``mpc.first_control_box``) and the ``ArrivalScoring`` (None:
        ``homotopy.selection: potential``, scored by the solve's cost)."""
        s = self.scenario
        obstacles = self.roles.obstacles(x_all, velocities, s.control, s.prediction.hold_after)
        box = first_control_box(s, None if applied is None else applied[self.roles.players], self._driven)
        if s.homotopy.selection != "arrival":
            return obstacles, box, None
        beyond = (self.roles.obstacles(x_all, velocities, s.control, s.prediction.hold_after,
                                       continuation_times(s.control))
                  if s.homotopy.conflict_delay else None)  # past the horizon (conflict_delay)
        return obstacles, box, ArrivalScoring(self.goals, s.simulation.goal_tolerance, s.homotopy.conflict_delay,
                                              self.separation, s.homotopy.conflict_min, beyond)

    def _free_task(self, x: np.ndarray, m: dict, obstacles, box, scoring, retry=None) -> tuple:
        """``solve_candidate``'s arguments for the free candidate (players' states ``x``,
        unpacked memory ``m``): the straight paths, its own cached plan; no plan needed.
        ``retry``: solved again from the references if the warm start fails (None: as
        ``_cached`` says)."""
        cached, steps, near = self._cached(m, self.K, None, int(round(m["cache_age"][0])))
        return (self.scenario.control, x, self.straight_paths, cached, steps, True, obstacles,
                near if retry is None else retry, False, None, box, scoring)

    @property
    def starts_ahead(self) -> bool:
        """Whether ``start_ahead`` can hand anything out: a free candidate and a worker."""
        return self.free and self.solver.workers > 0

    def start_ahead(self, x_all: np.ndarray, memory: np.ndarray, velocities=None, applied=None) -> bool:
        """Hand this tick's free candidate to a worker before the planner runs (its task needs
        no plan; the planner then plans in this process meanwhile): ``step`` takes the answer
        for its own free task if that is the same (``CandidateSolver.start``), so the plans
        are those without. False without a live worker, or when the deadlock watch keeps the
        free candidate out or a roundabout runs."""
        if not self.free or not self.solver.live_workers:
            return False
        m = self._packer.unpack(memory)
        x = x_all[self.roles.players]
        if np.any(m["roundabout_on"] > 0.5) or self._watch(x, m)["free_blocked"][0] > 0:
            return False
        return self.solver.start(solve_candidate, self._free_task(x, m, *self._tick_inputs(x_all, velocities, applied)))

    def step(self, x_all: np.ndarray, memory: np.ndarray, plan, velocities=None, applied=None):
        """One tick (``BaselineGame.step``'s interface)."""
        s = self.scenario
        K, S = self.K, self.slots
        obstacles, box, scoring = self._tick_inputs(x_all, velocities, applied)
        x = x_all[self.roles.players]
        m = self._packer.unpack(memory)
        if np.any(m["roundabout_on"] > 0.5):
            going = self._roundabout_tick(x_all, m, velocities, plan)
            if going is not None:
                return going
            m = dict(m, roundabout_on=np.zeros(len(x)))  # its last tick reset the watch
        previous = PlanMemory.from_arrays(m)
        previous_class = m["previous_class"] if m["has_previous"][0] > 0.5 else None
        candidates = list(plan.top)[:K] if plan is not None else []
        # per slot: its paths (points) and class; the free candidate's class is known once solved
        paths = [tuple(p.points for p in c.paths) for c in candidates] + [None] * (K - len(candidates))
        classes = [self.candidate_class(c) for c in candidates] + [None] * (S - len(candidates))
        if self.free:
            paths.append(self.straight_paths)
        available = [{tuple(cl[i]) for cl in classes if cl is not None} for i in range(self.num_players)]
        cache_age = int(round(m["cache_age"][0]))
        seen = getattr(plan, "seen", None)

        costs = np.full(S, np.inf)
        penalties = np.zeros(S)
        statuses = np.zeros(S)
        solutions = [None] * S
        iterates = [None] * S  # last iterates of failed candidates (SQP-RTI retry)
        by_arrival = s.homotopy.selection == "arrival"
        lam = s.homotopy.lambda_time if by_arrival else s.homotopy.lambda_pen
        watch = self._watch(x, m)
        # solved in this order: the free candidate first (its score bounds the others'), then Pi_top
        order = ([K] if self.free and watch["free_blocked"][0] <= 0 else []) + self._budgeted(
            classes[:len(candidates)], previous_class)
        tasks = []
        for k in order:
            if k == K:
                tasks.append(self._free_task(x, m, obstacles, box, scoring))
                continue
            penalties[k] = switching_penalty(classes[k], previous_class, available, lam)
            # near: another class's plan; solved from the references if it fails
            cached, retry, near = self._cached(m, k, classes[k], cache_age)
            tasks.append((s.control, x, paths[k], cached, retry, False, obstacles, near, False,
                          self.absent_pairs(candidates[k]), box, scoring))

        tol = s.simulation.goal_tolerance

        # switching between the free candidate and Pi_top costs once more, whatever the
        # classes (the two solve different problems, and ties would alternate between them):
        # lam back to the free candidate, homotopy.lambda_enter (arrival) away from it
        was_free = previous_class is not None and m["previous_free"][0] > 0.5
        if self.free and previous_class is not None:
            enter = s.homotopy.lambda_enter if by_arrival and was_free else lam
            for k in order:
                penalties[k] += enter * float((k == K) != was_free)

        scored = {}  # k: (solution, its score); cannot_win asks again for the same ones
        floors = {}  # k: its score's lower bound (the tick's x and paths[k]: asked again too)

        def score(k, sol) -> float:
            """The selection score: Phi_h + lambda (the paper), or the summed arrival times +
            lambda (+ ``conflict_delay`` with homotopy.conflict_delay); the free candidate's
            penalty from the class its solution realizes."""
            if k in scored and scored[k][0] is sol:
                return scored[k][1]
            if classes[k] is None:
                classes[k] = self.realized_class(sol.states, x_all, seen)
                penalties[k] += switching_penalty(classes[k], previous_class, available, lam)
            if by_arrival:  # keeping clear of the predicted agents first (the soft rows' intrusion)
                arrival, intrusion, conflict = sol.score_parts  # solve_candidate's
                value = arrival + penalties[k] + intrusion
                if conflict is not None:
                    value += conflict
            else:
                value = sol.cost + penalties[k] + s.game.rti_slack_penalty * sol.intrusion
            scored[k] = (sol, value)
            return value

        def cannot_win(n, earlier):
            """Its penalty plus its score's lower bound (Phi_h >= 0, or the arrival times'
            bound along its paths) is at least the best score before it. (A candidate of the
            class the free candidate realizes is still solved: tracking the planner's path
            around the others can reach the goals sooner than the straight line.)"""
            k = order[n]
            if k == K:
                return False
            best = min((score(order[j], sol) for j, sol in enumerate(earlier)
                        if sol is not None and sol.success), default=np.inf)
            if best < np.inf and interrupt.requested():
                return True  # Ctrl-C: the run ends at this step, keep what we have
            if k not in floors:
                floors[k] = (arrival_lower_bound(x, paths[k], self.goals, s.control, s.limits, tol)
                             if by_arrival else 0.0)
            return penalties[k] + floors[k] >= best

        start = time.perf_counter()
        results = self.solver.solve_in_order(tasks, solve_candidate, cannot_win)

        def none_succeeded():
            return not any(r is not None and r.success for r in results)

        escapes = s.game.fallback == "nh-orca"
        watching = self.free and K not in order  # the deadlock watch keeps the free candidate out
        jam = None  # the free plan that keeps the jam the watch caught standing (game.fallback nh-orca)
        if watching and none_succeeded():
            # but no class is feasible: the baseline's own tick (with its retry) rather than a
            # fallback, unless (game.fallback nh-orca) its plan is the jam itself: then
            # NH-ORCA's step (below) gets the robots moving
            order.append(K)
            tasks.append(self._free_task(x, m, obstacles, box, scoring, retry=True))
            free = solve_candidate(self.ocp, *tasks[-1])
            jam = free.states if escapes and free.success and self._jammed(free.states, x, watch["caught"]) else None
            results.append(None if jam is not None else free)
        if s.homotopy.retry_failed and none_succeeded() and not (watching and escapes):
            # every candidate failed: those warm-started are solved again from their references,
            # patiently (SQP-RTI: more steps), before the tick falls back, as the baseline does
            # (not one solved with its own retry, t[7]: the free candidate's just above)
            again = [n for n, (r, t) in enumerate(zip(results, tasks))
                     if r is not None and t[3] is not None and not t[7]]
            redo = self.solver.solve_in_order([tasks[n][:3] + (None, ()) + tasks[n][5:7] + (False, True)
                                               + tasks[n][9:] for n in again], solve_candidate)
            for n, r in zip(again, redo):
                if r.success or not np.all(np.isfinite(results[n].states)):
                    results[n] = r
        game_time = time.perf_counter() - start
        statuses[[k for k in range(len(candidates)) if k not in order]] = SKIPPED  # homotopy.solve_budget
        for k, sol in zip(order, results):
            if sol is None:
                statuses[k] = SKIPPED
                continue
            statuses[k] = sol.status
            if sol.success:
                solutions[k] = sol
                costs[k] = score(k, sol)
            elif self.retry_steps and np.all(np.isfinite(sol.states)):
                iterates[k] = sol
        feasible = int(np.isfinite(costs).sum())
        diag = self._diagnostics(plan, 1e3 * game_time, feasible, costs, penalties, statuses)

        if feasible == 0:
            started = (self._start_roundabout(x, jam)
                       if s.homotopy.roundabout and watching and jam is not None else None)
            going = self._roundabout_tick(x_all, dict(m, **started), velocities, plan) if started else None
            if going is not None:
                return going
            tick = fallback_tick(previous, s.limits, None, x, s.control.dt, self.separation,
                                 s.game.replay_tolerance, self._driven, obstacles,
                                 escape_commands(s, x_all, velocities, self.roles.players),
                                 replay=not (watching and escapes))
            m_new = dict(m, **tick.memory.as_arrays(), **watch, free_applied=[0.0])
            if any(it is not None for it in iterates):
                # SQP-RTI: the next tick continues from this tick's iterates, not last success's
                m_new.update(self._cache(classes, solutions, iterates))
            else:
                m_new["cache_age"] = [cache_age + 1]
            diag.update(self._unsolved(float(statuses[order[0]]) if order else 0.0, roundabout=False))
            return self.roles.full_command(tick.command), self._packer.pack(**m_new), diag

        best = int(np.argmin(costs))
        tick = success_tick(solutions[best])
        turning, turn_commands, stood = self._goal_turn(x, m, solutions[best].states, paths[best])
        turning &= self._driven  # a scripted player's command is its script's
        command = np.where(turning[:, None], turn_commands, tick.command)
        selected = classes[best]
        switches = 0 if previous_class is None else int(
            sum(not same_class(a, b) for a, b in zip(selected, previous_class)))
        memory = self._packer.pack(
            **tick.memory.as_arrays(), has_previous=[1.0], previous_class=selected,
            previous_free=[float(best == K)], **watch,
            free_applied=[float(best == K and watch["free_blocked"][0] <= 0)], goal_turn_for=stood,
            **self._cache(classes, solutions, iterates))
        diag.update(status=float(statuses[best]), solved=1.0, failures=0.0,
                    class_switches=float(switches), selected=float(best), goal_turns=float(turning.sum()),
                    roundabout_ticks=0.0,
                    **dict(zip(self.class_fields, np.where(selected == ABSENT, np.nan,
                                                           selected).reshape(-1).astype(float))))
        return self.roles.full_command(command), memory, diag
