"""Benchmark commands that anyone can rerun; they print median and spread, never assert."""

from __future__ import annotations

import json
import platform
import time

import numpy as np

from .config import Scenario
from .homotopy import plan_all, plan_for_players
from .prediction import Roles
from .scenarios import along_straight_lines, random_agents


def _stats(values) -> dict:
    v = np.asarray(values, dtype=float)
    return {"mean": float(v.mean()), "std": float(v.std()), "median": float(np.median(v)),
            "p10": float(np.percentile(v, 10)), "p90": float(np.percentile(v, 90)),
            "max": float(v.max())}


def planning_configuration(num_agents: int, seed: int):
    """Positions part-way through a seeded random crossing, and the goals.

    Each agent is a fraction f ~ U(0, 0.5) (one f per trial) along its straight line, so the
    planner sees the configurations a receding-horizon run meets: from the start to the
    congested middle.
    """
    agents = random_agents(num_agents, seed)
    f = np.random.default_rng(seed + 10_000).uniform(0.0, 0.5)
    return along_straight_lines(agents, f), np.array([a.goal for a in agents])


RICH_VALID = {3: 4, 4: 8, 5: 16}  # |Pi_valid| at least 2^(N-1) (more agents: 16)


def rich_configuration(num_agents: int, seed: int, scenario: Scenario):
    """Experiment 1's configurations (the paper: "selected to generate a rich set of valid
    homotopy combinations"): seeded crossings part-way, f ~ U(0.15, 0.45) along the straight
    lines, redrawn until every two agents are at least 1.2 m apart (the game's 1 m holds at
    the start: every trial starts feasible) and |Pi_valid| >= RICH_VALID[N] (the paper's
    snapshot planner). Returns (positions, goals, Pi_valid per agent)."""
    rng = np.random.default_rng([seed, 1])
    c = scenario.control
    for attempt in range(1000):
        agents = random_agents(num_agents, seed * 1000 + attempt)
        positions = along_straight_lines(agents, rng.uniform(0.15, 0.45))
        d = np.linalg.norm(positions[:, None] - positions[None], axis=-1)
        if d[np.triu_indices(num_agents, 1)].min() < 1.2:
            continue
        goals = np.array([a.goal for a in agents])
        per_agent = plan_all(positions, goals, scenario.planner, c.v_ref * c.dt)
        if np.prod([len(p) for p in per_agent]) >= RICH_VALID.get(num_agents, 16):
            return positions, goals, per_agent
    raise ValueError(f"seed: no rich configuration of {num_agents} agents for seed {seed}")  # pragma: no cover


def bench_planner(agent_counts, trials: int, scenario: Scenario | None = None) -> dict:
    """Planner (Algorithm 1, with the encounter points of ``planner.others: predicted``) and
    prefilter (Algorithm 2) time per planning call of the planner system."""
    s = scenario or Scenario()
    out = {"machine": f"{platform.machine()} {platform.processor() or ''}".strip(),
           "python": platform.python_version(), "trials": trials, "rows": []}

    def plan(pos, goals):
        """What the planner system runs: ``plan_for_players``, every agent a player, no plan yet."""
        roles = Roles(np.arange(len(pos)), np.arange(0), (), len(pos))
        return plan_for_players(pos, goals, s, roles, None, np.zeros((len(pos), 2)))

    plan(*planning_configuration(3, 0))
    for n in agent_counts:
        planner, prefilter, total, valid = [], [], [], []
        for trial in range(trials):
            pos, goals = planning_configuration(n, trial)
            t0 = time.perf_counter()
            result = plan(pos, goals)
            total.append(1e3 * (time.perf_counter() - t0))
            planner.append(total[-1] - result.prefilter_ms)  # Algorithm 1 and the encounter points
            prefilter.append(result.prefilter_ms)
            valid.append(result.num_valid)
        out["rows"].append({"agents": n, "planner_ms": _stats(planner),
                            "prefilter_ms": _stats(prefilter), "total_ms": _stats(total),
                            "num_valid": _stats(valid)})
    return out


def format_planner_table(result: dict) -> str:
    lines = [f"planner benchmark: {result['trials']} seeded scenarios per N, "
             f"{result['machine']}, Python {result['python']}",
             f"{'N':>3} | {'planner [ms] mean ± std':>24} | {'prefilter [ms] mean ± std':>26} | "
             f"{'total median (p10-p90) [ms]':>28} | {'mean |Pi_valid|':>15}"]
    for r in result["rows"]:
        p, f, t = r["planner_ms"], r["prefilter_ms"], r["total_ms"]
        lines.append(f"{r['agents']:>3} | {p['mean']:>11.2f} ± {p['std']:<10.2f} | "
                     f"{f['mean']:>12.2f} ± {f['std']:<11.2f} | "
                     f"{t['median']:>9.2f} ({t['p10']:.2f}-{t['p90']:.2f}){'':>8} | "
                     f"{r['num_valid']['mean']:>15.0f}")
    return "\n".join(lines)


def write_json(result: dict, path) -> None:
    with open(path, "w") as f:
        json.dump(result, f, indent=2)
        f.write("\n")
