"""NhOrcaController: the NH-ORCA baseline with the same ports as PotentialGameMpc."""

from __future__ import annotations

import time

import numpy as np
from pydrake.systems.framework import EventStatus, LeafSystem

from ..config import Scenario
from ..dynamics import INPUT_SIZE, STATE_SIZE
from ..orca.nh_orca import nh_orca_commands


class NhOrcaController(LeafSystem):
    """Periodic discrete update every dt; input ``joint_state``; outputs ``command`` and
    ``diagnostics`` (state output ports).

    ORCA's velocity of an agent it commands is the holonomic velocity chosen for it at the
    previous tick (as in NH-ORCA), in discrete state; an agent it does not command (scripted,
    observed only) has the AgentPredictor's estimate (input ``velocities``; zero in
    ``stationary`` mode), as in the games. The symmetry-breaking perturbation is drawn from a
    generator seeded by (orca.seed, tick).
    """

    diagnostic_fields = ("orca_ms", "total_ms", "infeasible", "failures")

    def __init__(self, scenario: Scenario):
        super().__init__()
        self._scenario = scenario
        N = self._N = scenario.num_agents
        self._goals = np.array([a.goal for a in scenario.agents], dtype=float)
        self._joint_state = self.DeclareVectorInputPort("joint_state", STATE_SIZE * N)
        self._velocities = self.DeclareVectorInputPort("velocities", 2 * N)
        self._command = self.DeclareDiscreteState(INPUT_SIZE * N)
        # previous holonomic velocities, valid, tick
        self._memory = self.DeclareDiscreteState(2 * N + 2)
        modes = scenario.prediction_modes()
        self._observed = np.array([m != "commanded" for m in modes])
        self._moving = np.array([m != "stationary" for m in modes])
        self._diagnostics = self.DeclareDiscreteState(len(self.diagnostic_fields))
        self.DeclareStateOutputPort("command", self._command)
        self.DeclareStateOutputPort("diagnostics", self._diagnostics)
        self.DeclarePeriodicDiscreteUpdateEvent(scenario.control.dt, 0.0, self._tick)

    def _tick(self, context, discrete_state):
        start = time.perf_counter()
        s, N, dt = self._scenario, self._N, self._scenario.control.dt
        x = self._joint_state.Eval(context).reshape(N, STATE_SIZE)
        memory = context.get_discrete_state(self._memory).value()
        holonomic = memory[:2 * N].reshape(N, 2)
        valid, tick = memory[2 * N] > 0.5, int(memory[2 * N + 1])
        estimated = (self._velocities.Eval(context).reshape(N, 2) if self._velocities.HasValue(context)
                     else np.zeros((N, 2))) * self._moving[:, None]
        velocities = np.where(self._observed[:, None], estimated, holonomic if valid else 0.0)
        rng = np.random.default_rng([s.orca.seed, tick])
        holonomic, commands, infeasible = nh_orca_commands(
            x, velocities, self._goals, s.orca, s.limits, dt, rng)
        elapsed = 1e3 * (time.perf_counter() - start)
        discrete_state.get_mutable_vector(self._command).SetFromVector(commands.reshape(-1))
        discrete_state.get_mutable_vector(self._memory).SetFromVector(
            np.concatenate([holonomic.reshape(-1), [1.0, tick + 1]]))
        discrete_state.get_mutable_vector(self._diagnostics).SetFromVector(
            np.array([elapsed, elapsed, float(infeasible), 0.0]))
        return EventStatus.Succeeded()
