"""Receding-horizon execution shared by every potential-game controller.

One tick: warm-start from the previous plan shifted by the ticks since it was solved, solve,
apply u_0 (zero-order hold). A failed solve never crashes the run: the controller falls back
to the previous plan, shifted (its control for this instant), else brakes (v = 0, omega = 0
clipped to the bounds), and the failure is counted.
"""

from __future__ import annotations

import dataclasses as dc
from typing import Callable, Optional

import numpy as np

from ..config import LimitsConfig
from ..dynamics import rollout
from .ocp import OcpSolution


@dc.dataclass(frozen=True)
class PlanMemory:
    """The last successful plan and its age in ticks; packed into the MPC's discrete state."""

    valid: bool
    age: int
    states: np.ndarray    # (N, T+1, 3)
    commands: np.ndarray  # (N, T, 2)

    @staticmethod
    def size(num_agents: int, horizon: int) -> int:
        return 2 + num_agents * (3 * (horizon + 1) + 2 * horizon)

    @staticmethod
    def empty(num_agents: int, horizon: int) -> "PlanMemory":
        return PlanMemory(False, 0, np.zeros((num_agents, horizon + 1, 3)),
                          np.zeros((num_agents, horizon, 2)))

    def pack(self) -> np.ndarray:
        return np.concatenate([[float(self.valid), float(self.age)],
                               self.states.reshape(-1), self.commands.reshape(-1)])

    @staticmethod
    def unpack(vector: np.ndarray, num_agents: int, horizon: int) -> "PlanMemory":
        N, T = num_agents, horizon
        nx = N * (T + 1) * 3
        return PlanMemory(bool(vector[0] > 0.5), int(round(vector[1])),
                          np.array(vector[2:2 + nx]).reshape(N, T + 1, 3),
                          np.array(vector[2 + nx:]).reshape(N, T, 2))


def shifted_guess(memory: PlanMemory, x_init: np.ndarray, steps: int, dt: float):
    """Warm start: the plan's controls shifted by ``steps`` (last one repeated), rolled out from x_init."""
    U = memory.commands
    T = U.shape[1]
    steps = min(steps, T)
    Us = np.concatenate([U[:, steps:], np.repeat(U[:, -1:], steps, axis=1)], axis=1)
    Xs = np.stack([rollout(x_init[i], Us[i], dt) for i in range(len(x_init))])
    return Xs, Us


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


def receding_horizon_tick(x_init: np.ndarray, memory: PlanMemory, limits: LimitsConfig,
                          dt: float, solve: Callable[[np.ndarray, Optional[tuple]], OcpSolution]
                          ) -> TickResult:
    """One MPC tick around ``solve(x_init, warm_start_or_None)`` (None: start from references)."""
    N = len(x_init)
    age = memory.age + 1
    warm = shifted_guess(memory, x_init, age, dt) if memory.valid else None
    solution = solve(x_init, warm)
    if not solution.success and warm is not None:
        # The shifted plan can lead the solver astray; retry once from the references.
        retry = solve(x_init, None)
        solution = dc.replace(retry, solve_time=retry.solve_time + solution.solve_time)
    if solution.success:
        new_memory = PlanMemory(True, 0, solution.states, solution.commands)
        return TickResult(solution.commands[:, 0].copy(), new_memory, solution, True, "")
    T = memory.commands.shape[1]
    if memory.valid and age < T:
        command = np.clip(memory.commands[:, age],
                          [limits.v_min, limits.omega_min], [limits.v_max, limits.omega_max])
        return TickResult(command, dc.replace(memory, age=age), solution, False, "previous-plan")
    return TickResult(brake_command(N, limits), PlanMemory.empty(N, T), solution, False, "brake")
