"""Where the other agents will be (DESIGN.md section 9); plain numpy, below ``homotopy`` and
``game``. One module owns prediction: the planner, the games, NH-ORCA and the hardware path
all take their predictions from here.

* A *player* (a robot the game commands) is predicted by its last selected plan, shifted to
  now, then the straight line from the plan's end to its goal at v_ref
  (``plan_then_goal``); with no plan yet, that straight line from where it is.
* A *predicted* agent (scripted in simulation, observed only on hardware) is predicted from its
  observed poses: ``constant-velocity`` (``VelocityEstimate``: finite differences, low-pass
  filtered, capped) or ``stationary``. ``player`` keeps it a player of the game (the paper's
  model of its irrational agent).
* ``encounter_points``: where agent i will meet each other agent, for the homotopy planner.
* ``held_command_clearance``: how close a robot holding a command comes to predicted agents, for
  the safety filter and the fallback's escape.
"""

from __future__ import annotations

import dataclasses as dc
from typing import Optional

import numpy as np

from .dynamics import rollout

PREDICTION_MODES = ("constant-velocity", "stationary", "player")


def prediction_times(dt: float, duration: float) -> np.ndarray:
    """The time grid 0, dt, ..., >= duration [s]."""
    return dt * np.arange(int(np.ceil(max(duration, 0.0) / dt)) + 1)


def straight_line_motion(start: np.ndarray, goal: np.ndarray, speed: float,
                         times: np.ndarray) -> np.ndarray:
    """Positions (..., M, 2) of agents moving from ``start`` (..., 2) straight to ``goal`` at
    ``speed``, waiting at the goal once there."""
    start, goal = np.asarray(start, float), np.asarray(goal, float)
    d = goal - start
    length = np.linalg.norm(d, axis=-1, keepdims=True)
    unit = d / np.maximum(length, 1e-12)
    s = np.minimum(speed * np.asarray(times, float), length)  # (..., M)
    return start[..., None, :] + s[..., None] * unit[..., None, :]


def plan_then_goal(plan: np.ndarray, goals: np.ndarray, speed: float, dt: float,
                   times: np.ndarray) -> np.ndarray:
    """Players' predicted positions (N, M, 2): the plan (N, T+1, 2), whose step k is at k dt,
    then the straight line from its last point to the goal at ``speed``."""
    plan = np.asarray(plan, float)
    T = plan.shape[1] - 1
    k = np.asarray(times, float) / dt
    lo = np.clip(np.floor(k).astype(int), 0, T)
    hi = np.minimum(lo + 1, T)
    w = np.clip(k - lo, 0.0, 1.0)[None, :, None]
    inside = (1.0 - w) * plan[:, lo] + w * plan[:, hi]
    after = straight_line_motion(plan[:, -1], goals, speed, np.maximum(times - T * dt, 0.0))
    return np.where((k <= T)[None, :, None], inside, after)


def constant_velocity(positions: np.ndarray, velocities: np.ndarray, times: np.ndarray) -> np.ndarray:
    """Positions (N, M, 2) of agents keeping their velocities (N, 2)."""
    return (np.asarray(positions, float)[:, None, :]
            + np.asarray(velocities, float)[:, None, :] * np.asarray(times, float)[None, :, None])


def held_command_clearance(pose: np.ndarray, commands: np.ndarray, positions: np.ndarray,
                           velocities: np.ndarray, dt: float, duration: float,
                           first_step: int = 0) -> np.ndarray:
    """(C, M): how close a unicycle at ``pose`` holding each of ``commands`` (C, 2) for
    ``duration`` s comes to each agent at ``positions`` (M, 2) keeping ``velocities`` (M, 2),
    over the steps from ``first_step`` (0: now) on. A non-finite velocity counts as standing."""
    steps = max(1, int(round(duration / dt)))
    t = dt * np.arange(steps + 1)
    v = np.nan_to_num(np.asarray(velocities, float), nan=0.0, posinf=0.0, neginf=0.0)
    future = constant_velocity(np.asarray(positions, float)[:, :2], v, t)        # (M, S+1, 2)
    commands = np.asarray(commands, float).reshape(-1, 2)
    paths = rollout(np.asarray(pose, float), np.repeat(commands[:, None, :], steps, axis=1), dt)[..., :2]
    gaps = np.linalg.norm(paths[:, None, first_step:] - future[None, :, first_step:], axis=-1)
    return gaps.min(axis=2)


def predict(positions: np.ndarray, velocities: np.ndarray, modes, times: np.ndarray,
            hold_after: float = np.inf) -> np.ndarray:
    """Predicted agents' positions (N, M, 2) at ``times`` from where they are (N, 2): with
    ``constant-velocity`` at their estimated velocities (N, 2) for ``hold_after`` seconds,
    then standing; ``stationary`` where they are."""
    moving = np.array([m == "constant-velocity" for m in modes], bool)[:, None]
    v = np.where(moving, np.asarray(velocities, float), 0.0)
    return constant_velocity(positions, v, np.minimum(np.asarray(times, float), hold_after))


def encounter_points(positions: np.ndarray, goals: np.ndarray, speed: float,
                     trajectories: np.ndarray, times: np.ndarray) -> np.ndarray:
    """seen (N, N, 2): where agent i places every other agent j for its homotopy planner;
    seen[i, i] is i's own position.

    Agent i moves along its straight line to its goal at ``speed`` (until it gets there), j
    along its predicted trajectory (``trajectories`` (N, M, 2) at ``times``). At the instant
    t* they come closest, d* apart, j is placed beside i's line at i's position then, d* off
    it on j's side: p_i(t*) + d* n, n the normal of i's line towards p_j(t*). So i's straight
    line clears j's disk exactly when the two, moving, stay apart: an agent that crosses i's
    line and will have moved on when i gets there does not block it, two agents meeting
    head-on meet where they will pass, and a standing agent stays where it is (its foot on
    i's line is the closest point).
    """
    positions = np.asarray(positions, float)
    goals = np.asarray(goals, float)
    N = len(positions)
    own = straight_line_motion(positions, goals, speed, times)                   # (N, M, 2)
    arrive = np.linalg.norm(goals - positions, axis=1) / speed                   # (N,)
    gaps = np.linalg.norm(own[:, None] - trajectories[None], axis=-1)          # (N, N, M)
    late = times[None, :] > arrive[:, None] + (times[1] - times[0] if len(times) > 1 else 0.0)
    gaps = np.where(late[:, None, :], np.inf, gaps)
    meet = np.argmin(gaps, axis=-1)                                              # (N, N)
    rows = np.arange(N)[:, None]
    at_i = own[rows, meet]                                                        # (N, N, 2) p_i(t*)
    rel = trajectories[np.arange(N)[None, :], meet] - at_i                        # p_j(t*) - p_i(t*)
    d = goals - positions
    unit = d / np.maximum(np.linalg.norm(d, axis=1, keepdims=True), 1e-12)
    normal = np.stack([-unit[:, 1], unit[:, 0]], axis=1)[:, None, :]              # left of i's line
    side = np.sign(np.sum(rel * normal, axis=-1, keepdims=True))                  # 0: on the line
    seen = at_i + np.linalg.norm(rel, axis=-1, keepdims=True) * side * normal
    seen[np.arange(N), np.arange(N)] = positions
    return seen


class VelocityEstimate:
    """Filtered velocity of observed agents from successive poses (constant-velocity model).

    Each ``update(positions, elapsed)`` takes the finite difference to the previous poses,
    low-pass filters it (``alpha`` = weight of the newest difference) and caps its norm at
    ``max_speed``. The first call gives zero velocity. State: ``previous``, ``velocity``,
    ``valid`` (arrays, so a Drake system can keep them in its discrete state).
    """

    def __init__(self, num_agents: int, alpha: float, max_speed: float):
        self.alpha, self.max_speed = float(alpha), float(max_speed)
        self.previous = np.zeros((num_agents, 2))
        self.velocity = np.zeros((num_agents, 2))
        self.valid = False

    def update(self, positions: np.ndarray, elapsed: float) -> np.ndarray:
        positions = np.asarray(positions, float)[:, :2]
        if self.valid and elapsed > 0:
            raw = (positions - self.previous) / elapsed
            v = self.alpha * raw + (1.0 - self.alpha) * self.velocity
            speed = np.linalg.norm(v, axis=1, keepdims=True)
            self.velocity = v * np.minimum(1.0, self.max_speed / np.maximum(speed, 1e-12))
        self.previous = positions.copy()
        self.valid = True
        return self.velocity.copy()

    def reset(self) -> None:
        """Forget the poses seen so far: the next ``update`` starts again from zero velocity."""
        self.velocity[:] = 0.0
        self.valid = False

    def as_vector(self) -> np.ndarray:
        return np.concatenate([self.previous.reshape(-1), self.velocity.reshape(-1), [float(self.valid)]])

    def load(self, vector: np.ndarray) -> "VelocityEstimate":
        n = self.previous.size
        self.previous = np.asarray(vector[:n], float).reshape(-1, 2)
        self.velocity = np.asarray(vector[n:2 * n], float).reshape(-1, 2)
        self.valid = bool(vector[2 * n] > 0.5)
        return self


@dc.dataclass(frozen=True)
class Roles:
    """Who is what in a game: ``players`` (scenario indices; decision variables: the robots
    the game commands, and ``prediction: player`` agents) and ``predicted`` agents (data: their
    predicted positions enter the OCP), with each predicted agent's mode."""

    players: np.ndarray
    predicted: np.ndarray
    modes: tuple
    num_agents: int

    @staticmethod
    def of(scenario) -> "Roles":
        pred = scenario.predicted()
        modes = scenario.prediction_modes()
        return Roles(np.flatnonzero(~np.array(pred, bool)), np.flatnonzero(pred),
                     tuple(m for m, p in zip(modes, pred) if p), scenario.num_agents)

    def obstacles(self, x: np.ndarray, velocities, control, hold_after: float,
                  times: Optional[np.ndarray] = None) -> Optional[np.ndarray]:
        """The predicted agents' positions (O, T+1, 2) at k dt from now, or (O, M, 2) at
        ``times`` [s] from now (None: there are none)."""
        if not len(self.predicted):
            return None
        v = np.zeros((len(self.predicted), 2)) if velocities is None else velocities[self.predicted]
        if times is None:
            times = control.dt * np.arange(control.horizon + 1)
        return predict(x[self.predicted, :2], v, self.modes, times, hold_after)

    def full_command(self, commands: np.ndarray) -> np.ndarray:
        """Players' commands (P, 2) -> every agent's (N, 2), zeros for predicted agents."""
        out = np.zeros((self.num_agents, 2))
        out[self.players] = commands
        return out
