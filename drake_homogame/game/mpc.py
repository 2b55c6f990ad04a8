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
from ..metrics import pair_distances
from .ocp import OcpSolution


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


def shifted_guess(states: np.ndarray, commands: np.ndarray, x_init: np.ndarray, steps: int, dt: float):
    """Warm start: controls shifted by ``steps`` (last one repeated), rolled out from x_init."""
    T = commands.shape[1]
    steps = min(steps, T)
    Us = np.concatenate([commands[:, steps:], np.repeat(commands[:, -1:], steps, axis=1)], axis=1)
    return rollout(x_init, Us, dt), Us


def brake_command(num_agents: int, limits: LimitsConfig) -> np.ndarray:
    """v = 0, omega = 0, clipped to the bounds."""
    cmd = np.array([np.clip(0.0, limits.v_min, limits.v_max),
                    np.clip(0.0, limits.omega_min, limits.omega_max)])
    return np.tile(cmd, (num_agents, 1))


@dc.dataclass(frozen=True)
class TickResult:
    command: np.ndarray      # (N, 2), applied until the next tick
    memory: PlanMemory
    solution: Optional[OcpSolution]
    solved: bool
    fallback: str            # "", "previous-plan" or "brake"


def replay_is_safe(x_init: np.ndarray, commands: np.ndarray, dt: float, separation: float,
                   tolerance: float) -> bool:
    """Would ``commands`` (N, k, 2), replayed from the current states, keep every pair of robots
    at least ``separation`` apart (a pair already closer: no closer than now), to ``tolerance``?
    An accepted plan can fail this: SQP-RTI's check is on its linearized states, and on
    hardware, or with an agent that does not follow the game, the states drift from the plan."""
    if commands.shape[0] < 2 or commands.shape[1] == 0:
        return True
    d = pair_distances(rollout(x_init, commands, dt).swapaxes(0, 1))   # (k+1, pairs)
    return bool(np.all(d[1:] >= np.minimum(separation, d[0]) - tolerance))


def fallback_tick(memory: PlanMemory, limits: LimitsConfig, solution: Optional[OcpSolution],
                  x_init: np.ndarray, dt: float, separation: float, tolerance: float,
                  driven: Optional[Sequence[bool]] = None) -> TickResult:
    """No usable solution this tick: the previous plan's control for now, if the rest of the
    plan is safe to replay from ``x_init`` (``replay_is_safe``, over the pairs of agents the
    game drives: ``driven``, default all), else brake. An agent the game does not drive (a
    scripted one) is left out: its part of the plan is only a prediction, and braking for it
    would leave the others standing in its way."""
    N, T = memory.commands.shape[:2]
    age = memory.age + 1
    mine = np.ones(N, bool) if driven is None else np.asarray(driven, bool)
    if (memory.valid and age < T
            and replay_is_safe(x_init[mine], memory.commands[mine, age:], dt, separation, tolerance)):
        command = np.clip(memory.commands[:, age],
                          [limits.v_min, limits.omega_min], [limits.v_max, limits.omega_max])
        return TickResult(command, dc.replace(memory, age=age), solution, False, "previous-plan")
    return TickResult(brake_command(N, limits), PlanMemory.empty(N, T), solution, False, "brake")


def success_tick(solution: OcpSolution) -> TickResult:
    """Apply u_0 of a successful solve and remember the plan."""
    memory = PlanMemory(True, 0, solution.states, solution.commands)
    return TickResult(solution.commands[:, 0].copy(), memory, solution, True, "")


def receding_horizon_tick(x_init: np.ndarray, memory: PlanMemory, limits: LimitsConfig,
                          dt: float, solve: Callable[[np.ndarray, Optional[tuple]], OcpSolution],
                          separation: float, tolerance: float,
                          driven: Optional[Sequence[bool]] = None) -> TickResult:
    """One MPC tick around ``solve(x_init, warm_start_or_None)`` (None: start from references)."""
    warm = (shifted_guess(memory.states, memory.commands, x_init, memory.age + 1, dt)
            if memory.valid else None)
    solution = solve(x_init, warm)
    if not solution.success and warm is not None:
        # The shifted plan can lead the solver astray; retry once from the references.
        retry = solve(x_init, None)
        solution = dc.replace(retry, solve_time=retry.solve_time + solution.solve_time)
    if solution.success:
        return success_tick(solution)
    return fallback_tick(memory, limits, solution, x_init, dt, separation, tolerance, driven)
