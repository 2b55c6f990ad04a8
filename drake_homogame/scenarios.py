"""Seeded random scenarios that produce real interaction.

Distribution (``random_scenario(n, seed)``): agent k starts on a circle of radius
U(2.6, 3.1) m at angle a_k, the angles drawn uniformly and redrawn until every two starts are
at least ``min_separation`` apart; its goal lies across the centre at angle a_k + pi + U(-0.35,
0.35) rad and radius U(2.6, 3.1) m, redrawn until goals are as far apart too. Start-goal
distances are therefore about 5-6 m and the straight lines all pass near the middle. The
initial heading points at the goal, plus U(-0.3, 0.3) rad. For more than 5 agents the start
angles are evenly spaced with a jitter of a quarter gap and the radii grow by 0.15 m per
agent beyond 5 (uniform angles almost never leave room); beyond ``LARGE_FLEET`` = 12 agents
(large fleets, up to 16 and more) by 0.3 m more per agent beyond 12, so that jittered starts
stay ``min_separation`` apart (at N = 16 the ring is 5.45-5.95 m, the arc between
neighbours about 2.1 m). The same seed gives the same scenario on every machine (numpy's PCG64).
"""

from __future__ import annotations

import numpy as np

from .config import AgentConfig, Scenario, ScenarioError, ScriptedConfig, validate_scenario

MIN_SEPARATION = 1.2
LARGE_FLEET = 12  # agents: beyond this the ring grows faster (module docstring)


def _ring_points(rng, angles):
    n = len(angles)  # more room on the ring for more agents
    grow = 0.15 * max(n - 5, 0) + 0.3 * max(n - LARGE_FLEET, 0)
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


WALKER_KINDS = ("crossing", "head-on", "diagonal", "stop-and-go", "reversing", "standing")
WALKER_TURN_RATE = 2.0  # rad/s: a person turns on the spot
WALKER_CLEARANCE = 1.5  # m: the walker starts, stands and ends this far from the robots' starts and goals


def _meeting_point(agents) -> np.ndarray:
    """The point closest, in least squares, to every robot's straight line: where they meet."""
    A, b = np.zeros((2, 2)), np.zeros(2)
    for a in agents:
        s, g = np.asarray(a.start[:2]), np.asarray(a.goal)
        u = (g - s) / np.linalg.norm(g - s)
        M = np.eye(2) - np.outer(u, u)
        A += M
        b += M @ s
    return np.linalg.solve(A + 1e-9 * np.eye(2), b)


def walker_agent(kind: str, robots, rng, v_ref: float = 0.5) -> AgentConfig:
    """A walker who never yields, of one of ``WALKER_KINDS``, among the ``robots``, at
    U(0.2, 0.45) m/s (module docstring of ``walker_scenario``)."""
    meet = _meeting_point(robots)
    speed = float(rng.uniform(0.2, 0.45))
    arrive = np.mean([np.linalg.norm(meet - a.start[:2]) for a in robots]) / v_ref  # s, robots at the middle
    heading = rng.uniform(0.0, 2 * np.pi)
    u = np.array([np.cos(heading), np.sin(heading)])
    waits: list = []
    if kind in ("crossing", "stop-and-go", "reversing"):
        start = meet - u * speed * arrive * rng.uniform(0.8, 1.2)  # at the middle with the robots
        through = meet
        end = start if kind == "reversing" else meet + u * 3.5
        waypoints = [through, end]
        if kind == "stop-and-go":
            waits = [float(rng.uniform(2.0, 5.0)), 0.0]
    elif kind == "head-on":
        r = robots[int(rng.integers(len(robots)))]
        s, g = np.asarray(r.start[:2]), np.asarray(r.goal)
        along = (s - g) / np.linalg.norm(s - g)
        start = g - 1.6 * along + rng.uniform(-0.2, 0.2) * np.array([-along[1], along[0]])
        waypoints = [s + 1.0 * along]
    elif kind == "diagonal":
        through = meet + rng.uniform(-0.6, 0.6, 2)
        start = through - u * 3.2
        waypoints = [through, through + u * 3.2]
    else:  # standing next to a robot's path, for the whole run
        r = robots[int(rng.integers(len(robots)))]
        s, g = np.asarray(r.start[:2]), np.asarray(r.goal)
        along = (g - s) / np.linalg.norm(g - s)
        side = rng.choice([-1.0, 1.0]) * rng.uniform(0.8, 1.2)
        start = s + rng.uniform(0.35, 0.65) * (g - s) + side * np.array([-along[1], along[0]])
        waypoints = [start]
    first = np.asarray(waypoints[0]) - start
    theta = float(np.arctan2(first[1], first[0])) if np.hypot(*first) > 1e-6 else heading
    pts = [[float(p[0]), float(p[1])] for p in waypoints]
    return AgentConfig(name="H", start=[float(start[0]), float(start[1]), theta], goal=pts[-1],
                       scripted=ScriptedConfig(waypoints=pts, speed=speed, waits=waits,
                                               turn_rate=WALKER_TURN_RATE))


def walker_scenario(seed: int, base: Scenario | None = None) -> Scenario:
    """A seeded crossing of 2-4 robots (``random_agents``) with one walker H who never yields
    (``walker_agent``), of kind ``WALKER_KINDS[seed % 6]``: crossing the robots' meeting point
    when they get there, head-on along a robot's path, diagonal through the middle, stopping
    in the middle for 2-5 s and walking on, walking into the middle and back, or standing
    0.8-1.2 m beside a robot's path. Redrawn until the starts and goals are valid, the walker
    starts at least WALKER_CLEARANCE from every robot's start and ends (or stands) as far
    from every robot's goal: a person standing on a robot's goal, or starting on top of it,
    is a case no controller can pass."""
    import copy

    rng = np.random.default_rng([seed, 16])
    kind = WALKER_KINDS[seed % len(WALKER_KINDS)]
    for attempt in range(500):
        robots = random_agents(int(rng.integers(2, 5)), seed * 1000 + attempt)
        scenario = copy.deepcopy(base) if base is not None else Scenario()
        walker = walker_agent(kind, robots, rng, scenario.control.v_ref)
        stands = [walker.scripted.waypoints[-1]] + [
            wp for wp, w in zip(walker.scripted.waypoints, walker.scripted.waits) if w > 0]
        near = [np.hypot(*(np.asarray(walker.start[:2]) - a.start[:2])) for a in robots] + [
            np.hypot(*(np.asarray(p) - a.goal)) for p in stands for a in robots]
        if min(near) < WALKER_CLEARANCE:
            continue
        scenario.agents = robots + [walker]
        try:
            return validate_scenario(scenario)
        except ScenarioError:
            continue
    raise ValueError(f"seed: no valid walker scenario for seed {seed}")  # pragma: no cover
