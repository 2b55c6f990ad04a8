"""Seeded random scenarios that produce real interaction.

Distribution (``random_scenario(n, seed)``): agent k starts on a circle of radius
U(2.6, 3.1) m at angle a_k, the angles drawn uniformly and redrawn until every two starts are
at least ``min_separation`` apart; its goal lies across the centre at angle a_k + pi + U(-0.35,
0.35) rad and radius U(2.6, 3.1) m, redrawn until goals are as far apart too. Start-goal
distances are therefore about 5-6 m and the straight lines all pass near the middle. The
initial heading points at the goal, plus U(-0.3, 0.3) rad. For more than 5 agents the start
angles are evenly spaced with a jitter of a quarter gap and the radii grow by 0.15 m per
agent beyond 5 (uniform angles almost never leave room). The same seed gives the same
scenario on every machine (numpy's PCG64).
"""

from __future__ import annotations

import numpy as np

from .config import AgentConfig, Scenario, validate_scenario

MIN_SEPARATION = 1.2


def _ring_points(rng, angles):
    grow = 0.15 * max(len(angles) - 5, 0)  # more room on the ring for more agents
    radius = rng.uniform(2.6, 3.1, len(angles)) + grow
    return np.column_stack([radius * np.cos(angles), radius * np.sin(angles)])


def _well_separated(points, min_separation):
    d = np.linalg.norm(points[:, None] - points[None], axis=-1)
    return bool(np.all(d[np.triu_indices(len(points), 1)] >= min_separation))


def random_agents(num_agents: int, seed: int, min_separation: float = MIN_SEPARATION) -> list[AgentConfig]:
    """The agents of a random crossing (see the module docstring)."""
    rng = np.random.default_rng(seed)
    for _ in range(10000):
        if num_agents <= 5:
            angles = rng.uniform(0.0, 2 * np.pi, num_agents)
        else:  # uniform angles almost never leave room for 6+ agents: jittered even spacing
            gap = 2 * np.pi / num_agents
            angles = rng.uniform(0, 2 * np.pi) + gap * (np.arange(num_agents) + rng.uniform(-0.25, 0.25, num_agents))
        starts = _ring_points(rng, angles)
        goals = _ring_points(rng, angles + np.pi + rng.uniform(-0.35, 0.35, num_agents))
        if _well_separated(starts, min_separation) and _well_separated(goals, min_separation):
            break
    else:  # pragma: no cover - only for absurd agent counts
        raise ValueError(f"num_agents: cannot place {num_agents} agents {min_separation} m apart")
    heading = np.arctan2(goals[:, 1] - starts[:, 1], goals[:, 0] - starts[:, 0])
    heading += rng.uniform(-0.3, 0.3, num_agents)
    return [AgentConfig(name=f"R{k + 1}", start=[float(starts[k, 0]), float(starts[k, 1]), float(heading[k])],
                        goal=[float(goals[k, 0]), float(goals[k, 1])]) for k in range(num_agents)]


def random_scenario(num_agents: int, seed: int, base: Scenario | None = None) -> Scenario:
    """A validated scenario with ``random_agents``; other settings from ``base`` (or defaults)."""
    import copy
    scenario = copy.deepcopy(base) if base is not None else Scenario()
    scenario.agents = random_agents(num_agents, seed)
    return validate_scenario(scenario)


def along_straight_lines(agents, fraction: float) -> np.ndarray:
    """Positions (N, 2) a ``fraction`` of the way from each agent's start to its goal."""
    starts = np.array([a.start[:2] for a in agents], dtype=float)
    goals = np.array([a.goal for a in agents], dtype=float)
    return starts + fraction * (goals - starts)
