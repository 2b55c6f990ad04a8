"""The baseline potential game (paper eq. potential_BASE): straight-line references and
pairwise separation ||p^i_k - p^j_k||^2 >= 1 m^2, no homotopy reasoning."""

from __future__ import annotations

from typing import Optional

import numpy as np

from ..config import Scenario
from ..references import time_indexed_reference
from .ocp import OcpSolution, PotentialGameOcp


class BaselineGame:
    """Straight-line references tau_b from each agent's start to its goal, solved with g_b."""

    diagnostic_fields = ("game_ms", "total_ms", "status", "solved", "failures")

    def __init__(self, scenario: Scenario):
        self.scenario = scenario
        self.num_agents = scenario.num_agents
        self.paths = [np.array([a.start[:2], a.goal], dtype=float) for a in scenario.agents]
        self.ocp = PotentialGameOcp(scenario.num_agents, scenario.control, scenario.limits,
                                    scenario.weights, scenario.game, coupling="distance")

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
