"""Homotopy planning (Algorithm 1) and the heuristic prefilter (Algorithm 2); numpy/scipy only."""

from __future__ import annotations

import dataclasses as dc
import time

import numpy as np

from ..config import PlannerConfig, PrefilterConfig
from .planner import HomotopyPath, plan_agent, plan_all
from .prefilter import JointCandidate, prefilter_top_k, prefilter_top_k_search
from .signatures import h_signature, winding_codes

__all__ = ["HomotopyPath", "JointCandidate", "HomotopyPlan", "homotopy_plan", "plan_agent",
           "plan_all", "prefilter_top_k", "h_signature", "winding_codes"]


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


def homotopy_plan(positions: np.ndarray, goals: np.ndarray, planner: PlannerConfig,
                  prefilter: PrefilterConfig, step: float, dt: float, pool=None) -> HomotopyPlan:
    """Algorithm 1 then Algorithm 2 for the current joint positions (N, 2); ``pool``: see
    ``plan_all``."""
    t0 = time.perf_counter()
    per_agent = plan_all(np.asarray(positions, float), np.asarray(goals, float), planner, step, pool)
    t1 = time.perf_counter()
    num_valid = int(np.prod([len(p) for p in per_agent]))
    search = prefilter.search
    if search == "auto":
        search = "branch-and-bound" if num_valid > prefilter.exhaustive_limit else "exhaustive"
    top = (prefilter_top_k_search if search == "branch-and-bound" else prefilter_top_k)(
        per_agent, prefilter, dt)
    t2 = time.perf_counter()
    return HomotopyPlan(tuple(tuple(p) for p in per_agent), tuple(top), num_valid,
                        1e3 * (t1 - t0), 1e3 * (t2 - t1))


def plan_to_dict(plan: HomotopyPlan, names) -> dict:
    """The ``paths.json`` format: every agent's class paths and the top-K signatures."""
    return {
        "agents": [{"name": names[i],
                    "paths": [{"signature": p.signature(names), "length": p.length,
                               "points": np.round(p.points, 4).tolist()} for p in paths]}
                   for i, paths in enumerate(plan.per_agent)],
        "num_valid": plan.num_valid,
        "top_k": [{"score": c.score, "signatures": c.signatures(names)} for c in plan.top],
    }
