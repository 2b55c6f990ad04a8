"""The baseline potential game (paper eq. potential_BASE): straight-line references and
pairwise separation ||p^i_k - p^j_k||^2 >= 1 m^2, no homotopy reasoning."""

from __future__ import annotations

from typing import Optional

import numpy as np

from ..config import Scenario
from ..references import time_indexed_reference
from .mpc import Packer, PlanMemory, receding_horizon_tick
from . import make_ocp
from .ocp import OcpSolution


class BaselineGame:
    """Straight-line references tau_b from each agent's start to its goal, solved with g_b.

    The game interface used by ``PotentialGameMpc``: ``step(x, memory, plan)`` returns the
    command, the new memory vector and this tick's diagnostics.
    """

    needs_plan = False
    diagnostic_fields = ("game_ms", "total_ms", "status", "solved", "failures")
    cumulative_fields = ("failures",)

    def __init__(self, scenario: Scenario):
        self.scenario = scenario
        self.num_agents = scenario.num_agents
        self.horizon = scenario.control.horizon
        self.paths = [np.array([a.start[:2], a.goal], dtype=float) for a in scenario.agents]
        self.ocp = make_ocp(scenario.num_agents, scenario.control, scenario.limits,
                            scenario.weights, scenario.game, coupling="distance")
        self._packer = Packer(PlanMemory.shapes(self.num_agents, self.horizon))
        self.memory_size = self._packer.size

    def initial_memory(self) -> np.ndarray:
        return self._packer.pack(**PlanMemory.empty(self.num_agents, self.horizon).as_arrays())

    def references(self, x_init: np.ndarray) -> np.ndarray:
        """tau_b (N, T+1, 2): time-indexed along each straight line from current progress."""
        c = self.scenario.control
        return np.stack([time_indexed_reference(p, x[:2], c.v_ref, c.dt, c.horizon)
                         for p, x in zip(self.paths, x_init)])

    def solve(self, x_init: np.ndarray, warm: Optional[tuple]) -> OcpSolution:
        refs = self.references(x_init)
        if warm is None:
            warm = self.ocp.guess_from_references(x_init, refs)
        return self.ocp.solve(x_init, refs, *warm)

    def step(self, x: np.ndarray, memory: np.ndarray, plan=None):
        s = self.scenario
        previous = PlanMemory.from_arrays(self._packer.unpack(memory))
        tick = receding_horizon_tick(x, previous, s.limits, s.control.dt, self.solve,
                                     s.game.min_distance, s.game.replay_tolerance, s.game_driven())
        diag = {"game_ms": 1e3 * tick.solution.solve_time,
                "status": float(tick.solution.status),
                "solved": float(tick.solved),
                "failures": 0.0 if tick.solved else 1.0}
        return tick.command, self._packer.pack(**tick.memory.as_arrays()), diag
