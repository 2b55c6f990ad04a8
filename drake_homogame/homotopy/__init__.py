"""Homotopy planning (Algorithm 1) and the heuristic prefilter (Algorithm 2); numpy/scipy only."""

from __future__ import annotations

import dataclasses as dc
import time

import numpy as np

from ..config import PlannerConfig, PrefilterConfig
from ..prediction import (encounter_points, plan_then_goal, predict, prediction_times,
                          straight_line_motion)
from .planner import HomotopyPath, plan_agent, plan_all
from .prefilter import JointCandidate, prefilter_top_k, prefilter_top_k_search
from .signatures import h_signature, winding_codes

__all__ = ["HomotopyPath", "JointCandidate", "HomotopyPlan", "homotopy_plan", "plan_agent",
           "plan_all", "plan_for_players", "predicted_encounters", "prefilter_top_k", "h_signature",
           "winding_codes"]


@dc.dataclass(frozen=True, eq=False)
class HomotopyPlan:
    """What the planner hands the game each tick: Pi_valid^i per agent and Pi_top."""

    def __deepcopy__(self, memo):  # immutable: Drake's Value clones share it
        return self

    per_agent: tuple          # tuple of tuples of HomotopyPath
    top: tuple                # Pi_top: JointCandidates, best first
    num_valid: int            # |Pi_valid| = prod |Pi_valid^i|
    planner_ms: float
    prefilter_ms: float
    seen: object = None       # (N, N, 2): where each agent's planner placed the others (None: now)


def homotopy_plan(positions: np.ndarray, goals: np.ndarray, planner: PlannerConfig,
                  prefilter: PrefilterConfig, step: float, dt: float, pool=None,
                  seen: np.ndarray | None = None, agents=None,
                  fixed: np.ndarray | None = None) -> HomotopyPlan:
    """Algorithm 1 then Algorithm 2 for the current joint positions (N, 2); ``pool`` and
    ``seen`` (where each agent places the others): see ``plan_all``. ``agents``: the agents
    planned for (default all; the others are obstacles only), ``fixed`` (F, M, 2): the
    predicted agents' positions every dt, in the prefilter's proximity term."""
    t0 = time.perf_counter()
    per_agent = plan_all(np.asarray(positions, float), np.asarray(goals, float), planner, step,
                         pool, seen, agents)
    t1 = time.perf_counter()
    num_valid = int(np.prod([len(p) for p in per_agent]))
    search = prefilter.search
    if search == "auto":
        search = "branch-and-bound" if num_valid > prefilter.exhaustive_limit else "exhaustive"
    top = (prefilter_top_k_search if search == "branch-and-bound" else prefilter_top_k)(
        per_agent, prefilter, dt, fixed=fixed)
    t2 = time.perf_counter()
    if seen is not None:
        seen = np.array(seen, float)
        seen.setflags(write=False)
    return HomotopyPlan(tuple(tuple(p) for p in per_agent), tuple(top), num_valid,
                        1e3 * (t1 - t0), 1e3 * (t2 - t1), seen)


def predicted_trajectories(positions: np.ndarray, goals: np.ndarray, control, plans=None,
                           players=None, predicted=None):
    """(times, trajectories (N, M, 2)) over the time the slowest agent needs to its goal at
    v_ref: the players (``players``, default all) by ``plans`` (P, T+1, 2: their last applied
    plan from now on) then straight to their goals at v_ref, or with no plans straight from
    where they are; the predicted agents by ``predicted(times)`` (O, M, 2)."""
    positions, goals = np.asarray(positions, float), np.asarray(goals, float)
    players = np.arange(len(positions)) if players is None else np.asarray(players)
    v, dt = control.v_ref, control.dt
    duration = float(np.max(np.linalg.norm(goals[players] - positions[players], axis=1))) / v + dt
    times = prediction_times(dt, duration)
    trajectories = np.repeat(positions[:, None, :], len(times), axis=1)
    if plans is None:
        trajectories[players] = straight_line_motion(positions[players], goals[players], v, times)
    else:
        plans = np.array(plans, float)
        plans[:, 0] = positions[players]  # the plan's first step is now: where they are
        trajectories[players] = plan_then_goal(plans, goals[players], v, dt, times)
    others = np.setdiff1d(np.arange(len(positions)), players)
    if len(others) and predicted is not None:
        trajectories[others] = predicted(times)
    return times, trajectories


def predicted_encounters(positions: np.ndarray, goals: np.ndarray, plans, control) -> np.ndarray:
    """seen (N, N, 2) for ``planner.others: predicted``: each agent's encounter point with every
    other (``prediction.encounter_points``), every agent a player (``predicted_trajectories``)."""
    times, trajectories = predicted_trajectories(positions, goals, control, plans)
    return encounter_points(np.asarray(positions, float), np.asarray(goals, float), control.v_ref,
                            trajectories, times)


def plan_for_players(positions: np.ndarray, goals: np.ndarray, scenario, roles, plans,
                     velocities: np.ndarray, pool=None) -> HomotopyPlan:
    """Algorithms 1 and 2 for the players of ``roles`` (``prediction.Roles``) among every
    agent: with ``planner.others: predicted`` each player sees the others where it will meet
    them (players by their last plan ``plans``, predicted agents by their prediction mode and
    ``velocities``); the prefilter's proximity counts the predicted agents where they will be."""
    c, p = scenario.control, scenario.prediction
    positions, goals = np.asarray(positions, float), np.asarray(goals, float)
    times, trajectories = predicted_trajectories(
        positions, goals, c, plans, roles.players,
        lambda t: predict(positions[roles.predicted], velocities[roles.predicted], roles.modes, t, p.hold_after))
    seen = (encounter_points(positions, goals, c.v_ref, trajectories, times)
            if scenario.planner.others == "predicted" else None)
    fixed = trajectories[roles.predicted] if len(roles.predicted) else None
    return homotopy_plan(positions, goals, scenario.planner, scenario.prefilter, c.v_ref * c.dt, c.dt,
                         pool, seen, roles.players, fixed)


def plan_to_dict(plan: HomotopyPlan, names) -> dict:
    """The ``paths.json`` format: every planned agent's class paths and the top-K signatures."""
    return {
        "agents": [{"name": names[paths[0].agent],
                    "paths": [{"signature": p.signature(names), "length": p.length,
                               "points": np.round(p.points, 4).tolist()} for p in paths]}
                   for paths in plan.per_agent if paths],
        "num_valid": plan.num_valid,
        "top_k": [{"score": c.score, "signatures": c.signatures(names)} for c in plan.top],
    }
