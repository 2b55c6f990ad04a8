"""Receding-horizon execution shared by every potential-game controller.

One tick: warm-start from the previous plan shifted by the ticks since it was solved, solve,
apply u_0 (zero-order hold). A failed solve never crashes the run: the controller falls back
to the previous plan, shifted (its control for this instant), as long as the rest of that
plan, rolled out from the current states, keeps the robots apart (``replay_is_safe``); else
it brakes (v = 0, omega = 0 clipped to the bounds). The failure is counted.

The controller's memory lives in the MPC system's discrete state, so it is packed into one
flat vector (:class:`Packer`).
"""

from __future__ import annotations

import dataclasses as dc
from math import prod
from typing import Callable, Optional, Sequence

import numpy as np

from ..config import LimitsConfig
from ..dynamics import rollout
from ..hardware.safety import CommandFilter
from ..metrics import pair_distances
from ..prediction import held_command_clearance

from .ocp import OcpSolution


def obstacle_margin(scenario) -> np.ndarray:
    """(T,) distance every player keeps from a predicted agent at k = 1..T: game.min_distance
    plus prediction.margin_growth per second ahead (the prediction grows less certain)."""
    c = scenario.control
    return scenario.game.min_distance + scenario.prediction.margin_growth * c.dt * np.arange(1, c.horizon + 1)


class Packer:
    """Packs named float arrays of fixed shapes into one flat vector and back."""

    def __init__(self, shapes: dict):
        self.shapes = dict(shapes)
        self.slices = {}
        offset = 0
        for name, shape in self.shapes.items():
            n = prod(shape)
            self.slices[name] = slice(offset, offset + n)
            offset += n
        self.size = offset

    def pack(self, **arrays) -> np.ndarray:
        out = np.zeros(self.size)
        for name, value in arrays.items():
            out[self.slices[name]] = np.asarray(value, dtype=float).reshape(-1)
        return out

    def unpack(self, vector: np.ndarray) -> dict:
        vector = np.asarray(vector, dtype=float)
        return {n: vector[s].reshape(self.shapes[n]).copy() for n, s in self.slices.items()}


@dc.dataclass(frozen=True)
class PlanMemory:
    """The last successful plan and its age in ticks."""

    valid: bool
    age: int
    states: np.ndarray    # (N, T+1, 3)
    commands: np.ndarray  # (N, T, 2)

    @staticmethod
    def shapes(num_agents: int, horizon: int) -> dict:
        return {"valid": (1,), "age": (1,), "states": (num_agents, horizon + 1, 3),
                "commands": (num_agents, horizon, 2)}

    @staticmethod
    def empty(num_agents: int, horizon: int) -> "PlanMemory":
        return PlanMemory(False, 0, np.zeros((num_agents, horizon + 1, 3)),
                          np.zeros((num_agents, horizon, 2)))

    def as_arrays(self) -> dict:
        return {"valid": [float(self.valid)], "age": [float(self.age)], "states": self.states,
                "commands": self.commands}

    @staticmethod
    def from_arrays(a: dict) -> "PlanMemory":
        return PlanMemory(bool(a["valid"][0] > 0.5), int(round(a["age"][0])), a["states"], a["commands"])


def plan_from_next_tick(memory: PlanMemory) -> Optional[np.ndarray]:
    """Positions (N, T+1, 2) the remembered plan gives from the next tick on (step k at k dt
    after it; its last step repeated), what the others' plans predict for the planner
    (``prediction.plan_then_goal``); None without a plan."""
    T = memory.states.shape[1] - 1
    start = memory.age + 1
    if not memory.valid or start > T:
        return None
    return memory.states[:, np.minimum(np.arange(start, start + T + 1), T), :2]


def shifted_guess(states: np.ndarray, commands: np.ndarray, x_init: np.ndarray, steps: int, dt: float):
    """Warm start: controls shifted by ``steps`` (last one repeated), rolled out from x_init."""
    T = commands.shape[1]
    steps = min(steps, T)
    Us = np.concatenate([commands[:, steps:], np.repeat(commands[:, -1:], steps, axis=1)], axis=1)
    return rollout(x_init, Us, dt), Us


def first_control_box(scenario, applied: Optional[np.ndarray], driven: Sequence[bool]) -> Optional[tuple]:
    """u_0's box (lower, upper), each (P, 2), for the OCPs' ``first_control``: within the
    limits, what the safety filter's rate limits pass (``CommandFilter.rate_box``) after
    ``applied`` (P, 2), the command it applied last, for the players the game drives
    (``driven``); the limits for the others. None (the limits alone) without ``applied`` (no
    filter) or with ``game.plan_rate_limits`` false."""
    if applied is None or not scenario.game.plan_rate_limits:
        return None
    lim = scenario.limits
    low, high = lim.bounds()
    lower, upper = CommandFilter(lim, scenario.safety_settings(), scenario.control.dt).rate_box(applied)
    mine = np.asarray(driven, bool)[:, None]
    lower = np.where(mine, np.clip(lower, low, high), low)
    upper = np.where(mine, np.clip(upper, low, high), high)
    return lower, np.maximum(upper, lower)


def brake_command(num_agents: int, limits: LimitsConfig) -> np.ndarray:
    """v = 0, omega = 0, clipped to the bounds."""
    return np.tile(np.clip(np.zeros(2), *limits.bounds()), (num_agents, 1))


@dc.dataclass(frozen=True)
class TickResult:
    command: np.ndarray      # (N, 2), applied until the next tick
    memory: PlanMemory
    solution: Optional[OcpSolution]
    solved: bool
    fallback: str            # "", "previous-plan" or "brake"


def replay_is_safe(x_init: np.ndarray, commands: np.ndarray, dt: float, separation: float,
                   tolerance: float, obstacles: Optional[np.ndarray] = None) -> bool:
    """Would ``commands`` (N, k, 2), replayed from the current states, keep every pair of robots
    at least ``separation`` apart (a pair already closer: no closer than now), to ``tolerance``,
    and as far from every predicted agent (``obstacles`` (O, >= k+1, 2), from now)?
    An accepted plan can fail this: SQP-RTI's check is on its linearized states, and on
    hardware, or with an agent that does not follow the game, the states drift from the plan."""
    if commands.shape[1] == 0:
        return True
    states = rollout(x_init, commands, dt)                               # (N, k+1, 3)
    if commands.shape[0] >= 2:
        d = pair_distances(states.swapaxes(0, 1))                        # (k+1, pairs)
        if not np.all(d[1:] >= np.minimum(separation, d[0]) - tolerance):
            return False
    if obstacles is not None and len(obstacles):
        k = states.shape[1]
        d = np.linalg.norm(states[:, None, :, :2] - obstacles[None, :, :k], axis=-1)  # (N, O, k+1)
        if not np.all(d[..., 1:] >= np.minimum(separation, d[..., :1]) - tolerance):
            return False
    return True


def escape_commands(scenario, x_all: np.ndarray, velocities: Optional[np.ndarray],
                    players: Sequence[int], preferred=None) -> Optional[np.ndarray]:
    """``game.fallback: nh-orca``: the players' NH-ORCA commands (P, 2) from the joint state,
    every agent at its estimated velocity (``velocities`` (N, 2), the AgentPredictor's), for
    a tick with no solution and no safe plan to replay: braking there leaves robots that
    jammed standing for good (e.g. round a person standing in the crossing), NH-ORCA's local
    step gets them moving apart. None with ``fallback: brake``. ``preferred``: see
    ``nh_orca_commands`` (the homotopy game's roundabout)."""
    if scenario.game.fallback != "nh-orca":
        return None
    from ..orca.nh_orca import nh_orca_commands

    v = np.zeros((len(x_all), 2)) if velocities is None else np.asarray(velocities, float)
    goals = np.array([a.goal for a in scenario.agents], dtype=float)
    rng = np.random.default_rng(scenario.orca.seed)
    x_all = np.asarray(x_all, float)
    _, commands, _ = nh_orca_commands(x_all, v, goals, scenario.orca, scenario.limits,
                                      scenario.control.dt, rng, preferred)
    predicted = ~np.array(scenario.game_driven())
    out = commands[list(players)]
    if predicted.any():
        for n, p in enumerate(players):
            others = np.arange(len(x_all)) != p
            out[n] = clearance_escape(x_all[p], out[n], x_all[others, :2], v[others],
                                      predicted[others], scenario.limits, scenario.control.dt,
                                      scenario.game.min_distance)
    return out


ESCAPE_HORIZON = 2.0  # s that ``clearance_escape`` looks ahead
ESCAPE_SPEEDS = (0.0, 0.5, 1.0)  # fractions of v_max ...
ESCAPE_TURNS = (-1.0, -0.5, 0.0, 0.5, 1.0)  # ... and of the turn-rate bounds, held


def clearance_escape(pose: np.ndarray, command: np.ndarray, positions: np.ndarray,
                     velocities: np.ndarray, predicted: np.ndarray, limits: LimitsConfig, dt: float,
                     threat: float) -> np.ndarray:
    """A fallback command (ours, issue 16) for a robot that an agent we don't command (``predicted``
    (M,) bool of ``positions`` (M, 2), moving at ``velocities``) would come within ``threat``
    of in ESCAPE_HORIZON s if the robot stood still: of the commands held over that time (a
    grid of speeds and turn rates), the one whose closest approach to every other agent (the
    others at their velocities too) is largest, up to ``threat``; the nearest to ``command``
    (NH-ORCA's goal-directed step) among equals. Without such a threat: ``command``. NH-ORCA's
    step alone turns a robot in place in front of a walker who then walks into it."""
    standing = held_command_clearance(pose, np.zeros(2), positions, velocities, dt, ESCAPE_HORIZON)[0]
    if not np.any(predicted & (standing < threat)):
        return command
    v = np.array(ESCAPE_SPEEDS) * limits.v_max
    w = np.array([f * (limits.omega_max if f > 0 else -limits.omega_min) for f in ESCAPE_TURNS])
    grid = np.stack(np.meshgrid(v, w, indexing="ij"), -1).reshape(-1, 2)
    grid = np.vstack([grid, np.clip(command, *limits.bounds())])
    # from the next step on: the distances now are the same for every command
    closest = held_command_clearance(pose, grid, positions, velocities, dt, ESCAPE_HORIZON, first_step=1).min(axis=1)
    score = np.minimum(closest, threat)
    best = np.flatnonzero(score >= score.max() - 1e-9)
    return grid[best[np.argmin(np.linalg.norm(grid[best] - command, axis=1))]].copy()


def fallback_tick(memory: PlanMemory, limits: LimitsConfig, solution: Optional[OcpSolution],
                  x_init: np.ndarray, dt: float, separation: float, tolerance: float,
                  driven: Optional[Sequence[bool]] = None,
                  obstacles: Optional[np.ndarray] = None,
                  escape: Optional[np.ndarray] = None, replay: bool = True) -> TickResult:
    """No usable solution this tick: the previous plan's control for now, if the rest of the
    plan is safe to replay from ``x_init`` (``replay_is_safe``, over the pairs of players the
    game drives: ``driven``, default all, and against the predicted agents ``obstacles``),
    else brake, or apply ``escape`` (``escape_commands``) if given. A player the game does
    not drive (a scripted one in ``player`` mode) is left out: its part of the plan is only a
    guess, and braking for it would leave the others standing in its way. ``replay`` False:
    no replay (the plan is the jam that the homotopy game's deadlock watch is breaking)."""
    N, T = memory.commands.shape[:2]
    age = memory.age + 1
    mine = np.ones(N, bool) if driven is None else np.asarray(driven, bool)
    if (replay and memory.valid and age < T
            and replay_is_safe(x_init[mine], memory.commands[mine, age:], dt, separation, tolerance,
                               obstacles)):
        command = np.clip(memory.commands[:, age], *limits.bounds())
        return TickResult(command, dc.replace(memory, age=age), solution, False, "previous-plan")
    if escape is not None:
        command = np.where(mine[:, None], escape, brake_command(N, limits))
        return TickResult(command, PlanMemory.empty(N, T), solution, False, "escape")
    return TickResult(brake_command(N, limits), PlanMemory.empty(N, T), solution, False, "brake")


def success_tick(solution: OcpSolution) -> TickResult:
    """Apply u_0 of a successful solve and remember the plan."""
    memory = PlanMemory(True, 0, solution.states, solution.commands)
    return TickResult(solution.commands[:, 0].copy(), memory, solution, True, "")


def solve_warm_then_cold(ocp, x_init: np.ndarray, references: np.ndarray,
                         warm: Optional[tuple], steps: tuple = (),
                         obstacles: Optional[np.ndarray] = None, retry: bool = True,
                         patient: bool = False, absent=None, first_control=None) -> OcpSolution:
    """``ocp.solve`` from the warm start (None: from the references); a failed warm-started
    solve is retried once from the references (the shifted plan can lead the solver astray).
    Every game handles failures this way. ``steps`` ((max_steps,), SQP-RTI) applies to the
    warm-started solve only; ``obstacles``: the predicted agents' positions; ``retry`` False:
    no retry (the homotopy game retries its candidates itself, when all failed). A retry is
    ``patient`` (SQP-RTI: more steps, no giving up; ``patient`` True: this solve too). If both fail,
    the warm-started iterate is kept (SQP-RTI continues from it at the next tick); the solve
    times add up. ``absent``: the homotopy game's pairs without g_h (``ocp.pair_modes``);
    ``first_control``: u_0's box (``first_control_box``)."""
    kw = {} if obstacles is None else {"obstacles": obstacles}
    if absent is not None:
        kw["absent"] = absent
    kw["first_control"] = first_control
    if warm is None:
        return ocp.solve(x_init, references, *ocp.guess_from_references(x_init, references),
                         **kw, **({"patient": True} if patient else {}))
    solution = ocp.solve(x_init, references, *warm, *steps, **kw)
    if solution.success or not retry:
        return solution
    retry = ocp.solve(x_init, references, *ocp.guess_from_references(x_init, references), **kw,
                      patient=True)
    kept = retry if retry.success else solution
    return dc.replace(kept, solve_time=retry.solve_time + solution.solve_time)


def receding_horizon_tick(x_init: np.ndarray, memory: PlanMemory, limits: LimitsConfig,
                          dt: float, solve: Callable[[np.ndarray, Optional[tuple]], OcpSolution],
                          separation: float, tolerance: float,
                          driven: Optional[Sequence[bool]] = None,
                          obstacles: Optional[np.ndarray] = None,
                          escape: Optional[Callable[[], Optional[np.ndarray]]] = None) -> TickResult:
    """One MPC tick around ``solve(x_init, warm_start_or_None)`` (None: start from references;
    ``solve`` retries, ``solve_warm_then_cold``); ``escape()``: the fallback's commands
    instead of braking (``escape_commands``), asked for only on a failed tick."""
    warm = (shifted_guess(memory.states, memory.commands, x_init, memory.age + 1, dt)
            if memory.valid else None)
    solution = solve(x_init, warm)
    if solution.success:
        return success_tick(solution)
    return fallback_tick(memory, limits, solution, x_init, dt, separation, tolerance, driven,
                         obstacles, escape() if escape is not None else None)
