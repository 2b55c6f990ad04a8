"""Run metrics (DESIGN.md section 6): per agent reached / completion time / path length; over the
run minimum and mean inter-agent distance, collisions, solver failures, success."""

from __future__ import annotations

import json
from itertools import combinations
from pathlib import Path
from typing import Optional

import numpy as np

TIMING_FIELDS = ("planner_ms", "prefilter_ms", "game_ms", "orca_ms", "total_ms")


def pairs(num_agents: int) -> list[tuple[int, int]]:
    """The agent pairs (i < j), in the column order of ``pair_distances``."""
    return list(combinations(range(num_agents), 2))


def pair_distances(states: np.ndarray) -> np.ndarray:
    """Centre distances (S, pairs) from states (S, N, 3)."""
    ij = pairs(states.shape[1])
    if not ij:
        return np.zeros((len(states), 0))
    return np.stack([np.linalg.norm(states[:, i, :2] - states[:, j, :2], axis=1)
                     for i, j in ij], axis=1)


def _contacts(inside: np.ndarray) -> list[tuple[int, int]]:
    """The runs (first, end) of True in ``inside`` (S,)."""
    starts = np.flatnonzero(inside & ~np.concatenate([[False], inside[:-1]]))
    return [(int(k0), int(k0 + np.argmax(~inside[k0:])) if not inside[k0:].all() else len(inside))
            for k0 in starts]


def collision_events(times: np.ndarray, states: np.ndarray, robot_radius: float) -> list[dict]:
    """Every contact of a pair (centre distance < 2 r), at its closest instant:
    ``{"pair": (i, j), "index": k, "time": t, "distance": d}`` (k: the sample), in time order."""
    d = pair_distances(states)
    events = []
    for p, (i, j) in enumerate(pairs(states.shape[1])):
        for k0, k1 in _contacts(d[:, p] < 2.0 * robot_radius):
            k = k0 + int(np.argmin(d[k0:k1, p]))
            events.append({"pair": (i, j), "index": k, "time": float(times[k]), "distance": float(d[k, p])})
    return sorted(events, key=lambda e: e["time"])


def count_collisions(states: np.ndarray, robot_radius: float) -> int:
    """Number of times a pair of robots comes into contact (centre distance < 2 r)."""
    return len(collision_events(np.arange(len(states)), states, robot_radius))


def closest_approach(times: np.ndarray, states: np.ndarray) -> Optional[dict]:
    """The closest any pair came, as in ``collision_events`` (None: one agent)."""
    d = pair_distances(states)
    if not d.size:
        return None
    k, p = np.unravel_index(int(np.argmin(d)), d.shape)
    return {"pair": pairs(states.shape[1])[p], "index": int(k), "time": float(times[k]),
            "distance": float(d[k, p])}


CAUSED_SPEED = 0.05  # m/s: a robot closing in faster than this at a collision's closest approach caused it


def walker_contacts(times: np.ndarray, states: np.ndarray, driven, robot_radius: float) -> dict:
    """Between each driven robot and each agent we don't command (a walker): the closest
    distance, the collisions (entries into centre distance < 2 r) and the collisions the robot
    caused (at the collision's closest approach the robot moved towards the walker faster than
    ``CAUSED_SPEED``: a walker walking into a robot that stands or backs off is not the robot's)."""
    driven = np.asarray(driven, bool)
    robots, walkers = np.flatnonzero(driven), np.flatnonzero(~driven)
    out = {"min_walker_distance": None, "walker_collisions": 0, "robot_caused_collisions": 0}
    if not len(robots) or not len(walkers) or len(times) < 2:
        return out
    velocity = np.gradient(states[:, :, :2], times, axis=0)                   # (S, N, 2)
    closest = np.inf
    for r in robots:
        for w in walkers:
            gap = states[:, w, :2] - states[:, r, :2]
            d = np.hypot(gap[:, 0], gap[:, 1])
            closest = min(closest, float(d.min()))
            for k0, k1 in _contacts(d < 2.0 * robot_radius):
                k = k0 + int(np.argmin(d[k0:k1]))
                towards = float(velocity[k, r] @ gap[k] / max(d[k], 1e-9))
                out["walker_collisions"] += 1
                out["robot_caused_collisions"] += int(towards > CAUSED_SPEED)
    out["min_walker_distance"] = closest
    return out


def _stats(values: np.ndarray) -> dict:
    values = np.asarray(values, dtype=float)
    if values.size == 0:
        return {"mean": 0.0, "std": 0.0, "median": 0.0, "max": 0.0}
    return {"mean": float(np.mean(values)), "std": float(np.std(values)),
            "median": float(np.median(values)), "max": float(np.max(values))}


def compute_metrics(result) -> dict:
    """The metrics dictionary of a :class:`~drake_homogame.diagram.SimulationResult`."""
    scenario = result.scenario
    sim = scenario.simulation
    times, states = result.times, result.states
    agents = []
    driven = scenario.game_driven()
    for n, agent in enumerate(scenario.agents):
        dist = np.linalg.norm(states[:, n, :2] - np.asarray(agent.goal), axis=1)
        hit = np.flatnonzero(dist <= sim.goal_tolerance)
        reached = bool(hit.size)
        end = int(hit[0]) if reached else len(times) - 1
        path = float(np.sum(np.linalg.norm(np.diff(states[:end + 1, n, :2], axis=0), axis=1)))
        agents.append({
            "name": agent.name,
            "scripted": agent.scripted is not None,
            "observed": agent.scripted is None and not driven[n],
            "reached": reached,
            "completion_time": float(times[end]) if reached else None,
            "path_length": path,
        })
    d = pair_distances(states)
    collisions = count_collisions(states, sim.robot_radius)
    diag = result.diagnostics
    failures = int(diag["failures"][-1]) if "failures" in diag and len(diag["failures"]) else 0
    rational = [a for a, d in zip(agents, driven) if d]
    metrics = {
        **({"scenario": result.name} if getattr(result, "name", "") else {}),
        "controller": result.controller,
        "success": bool(all(a["reached"] for a in rational) and collisions == 0),
        "collisions": collisions,
        "solver_failures": failures,
        "sim_time": float(result.sim_time),
        "wall_time": float(result.wall_time),
        "termination": result.termination,
        "min_inter_agent_distance": float(d.min()) if d.size else None,
        "mean_inter_agent_distance": float(d.mean()) if d.size else None,
        "agents": agents,
        "step_time_ms": {f.removesuffix("_ms"): _stats(diag[f]) for f in TIMING_FIELDS if f in diag},
    }
    metrics.update(walker_contacts(times, states, driven, sim.robot_radius))
    metrics["safety_stops"] = dict(zip(("proximity", "predicted"),
                                       (int(v) for v in getattr(result, "safety_stops", (0, 0)))))
    for field in ("class_switches", "goal_turns", "roundabout_ticks"):  # cumulative: the last tick's count
        if field in diag and len(diag[field]):
            metrics[field] = int(diag[field][-1])
    return metrics


def write_metrics(metrics: dict, path: str | Path) -> None:
    Path(path).write_text(json.dumps(metrics, indent=2) + "\n")


def format_metrics_table(metrics: dict) -> str:
    """A plain-text table of the per-agent metrics and the run summary."""
    lines = [f"controller: {metrics['controller']}   success: {metrics['success']}   "
             f"collisions: {metrics['collisions']}   solver failures: {metrics['solver_failures']}",
             f"{'agent':<10}{'reached':>9}{'time [s]':>11}{'path [m]':>11}"]
    for a in metrics["agents"]:
        t = f"{a['completion_time']:.2f}" if a["completion_time"] is not None else "-"
        tag = " (scripted)" if a["scripted"] else " (observed)" if a.get("observed") else ""
        lines.append(f"{a['name']:<10}{str(a['reached']):>9}{t:>11}{a['path_length']:>11.2f}{tag}")
    mind, meand = metrics["min_inter_agent_distance"], metrics["mean_inter_agent_distance"]
    lines.append(f"inter-agent distance: min {mind:.2f} m, mean {meand:.2f} m   "
                 f"sim time {metrics['sim_time']:.1f} s (wall {metrics['wall_time']:.1f} s)")
    for stage, s in metrics["step_time_ms"].items():
        lines.append(f"step time {stage:<10} mean {s['mean']:7.1f} ms  std {s['std']:6.1f}  "
                     f"median {s['median']:7.1f}  max {s['max']:7.1f}")
    if "class_switches" in metrics:
        lines.append(f"class switches: {metrics['class_switches']}")
    if metrics.get("goal_turns"):
        lines.append(f"goal turns (ticks a robot turned in place toward its goal): {metrics['goal_turns']}")
    if metrics.get("roundabout_ticks"):
        lines.append(f"roundabout (ticks a jam circulated under NH-ORCA's steps): {metrics['roundabout_ticks']}")
    return "\n".join(lines)
