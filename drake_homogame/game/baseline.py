"""The baseline potential game (paper eq. potential_BASE): straight-line references and
pairwise separation ||p^i_k - p^j_k||^2 >= 1 m^2, no homotopy reasoning."""

from __future__ import annotations

from typing import Optional

import numpy as np

from ..config import Scenario
from ..references import time_indexed_reference
from ..prediction import Roles
from .mpc import (Packer, PlanMemory, escape_commands, first_control_box, obstacle_margin,
                  receding_horizon_tick, solve_warm_then_cold)
from . import make_ocp
from .ocp import OcpSolution


class BaselineGame:
    """Straight-line references tau_b from each player's start to its goal, solved with g_b.

    The game interface used by ``PotentialGameMpc``: ``step(x, memory, plan, velocities,
    applied)`` returns the command (every agent; zeros for a predicted one), the new memory
    vector and this tick's diagnostics (``applied``: the safety filter's last command, 2 per
    agent, or None; ``mpc.first_control_box``). Predicted agents (``Roles``) are data: their
    positions over the horizon (``velocities``: the predictor's estimate) enter the OCP as
    obstacles.
    """

    needs_plan = False
    diagnostic_fields = ("game_ms", "total_ms", "status", "solved", "failures")
    cumulative_fields = ("failures",)

    def __init__(self, scenario: Scenario):
        self.scenario = scenario
        self.num_agents = scenario.num_agents
        self.horizon = scenario.control.horizon
        self.roles = roles = Roles.of(scenario)
        self.num_players = P = len(roles.players)
        self.paths = [np.array([scenario.agents[n].start[:2], scenario.agents[n].goal], dtype=float)
                      for n in roles.players]
        self.ocp = make_ocp(P, scenario.control, scenario.limits, scenario.weights, scenario.game,
                            coupling="distance", obstacles=len(roles.predicted),
                            obstacle_margin=obstacle_margin(scenario))
        self._driven = np.array(scenario.game_driven())[roles.players]
        self._packer = Packer(PlanMemory.shapes(P, self.horizon))
        self.memory_size = self._packer.size

    def initial_memory(self) -> np.ndarray:
        return self._packer.pack(**PlanMemory.empty(self.num_players, self.horizon).as_arrays())

    def plan_memory(self, memory: np.ndarray) -> PlanMemory:
        """The last applied plan of the players held in ``memory`` (``mpc.plan_from_next_tick``)."""
        return PlanMemory.from_arrays(self._packer.unpack(memory))

    def references(self, x_init: np.ndarray) -> np.ndarray:
        """tau_b (P, T+1, 2): time-indexed along each straight line from current progress
        (``x_init``: the players' states)."""
        c = self.scenario.control
        return np.stack([time_indexed_reference(p, x[:2], c.v_ref, c.dt, c.horizon)
                         for p, x in zip(self.paths, x_init)])

    def solve(self, x_init: np.ndarray, warm: Optional[tuple], obstacles=None,
              first_control=None) -> OcpSolution:
        """The players' OCP from their states ``x_init``, away from ``obstacles``, u_0 within
        ``first_control``."""
        return solve_warm_then_cold(self.ocp, x_init, self.references(x_init), warm, (), obstacles,
                                    first_control=first_control)

    def step(self, x: np.ndarray, memory: np.ndarray, plan=None, velocities=None, applied=None):
        s = self.scenario
        box = first_control_box(s, None if applied is None else applied[self.roles.players], self._driven)
        previous = PlanMemory.from_arrays(self._packer.unpack(memory))
        obstacles = self.roles.obstacles(x, velocities, s.control, s.prediction.hold_after)
        xp = x[self.roles.players]
        tick = receding_horizon_tick(xp, previous, s.limits, s.control.dt,
                                     lambda x0, warm: self.solve(x0, warm, obstacles, box),
                                     s.game.min_distance, s.game.replay_tolerance, self._driven,
                                     obstacles, lambda: escape_commands(s, x, velocities, self.roles.players))
        diag = {"game_ms": 1e3 * tick.solution.solve_time,
                "status": float(tick.solution.status),
                "solved": float(tick.solved),
                "failures": 0.0 if tick.solved else 1.0}
        return self.roles.full_command(tick.command), self._packer.pack(**tick.memory.as_arrays()), diag
