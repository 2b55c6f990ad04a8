"""PotentialGameMpc: the receding-horizon game controller as a Drake system."""

from __future__ import annotations

import time

import numpy as np
from pydrake.systems.framework import EventStatus, LeafSystem

from ..config import LimitsConfig
from ..dynamics import INPUT_SIZE, STATE_SIZE
from ..game.mpc import PlanMemory, receding_horizon_tick


class PotentialGameMpc(LeafSystem):
    """Periodic discrete update every dt: one ``receding_horizon_tick`` of ``game``.

    Input ``joint_state`` (3N). Outputs ``command`` (2N, zero-order hold) and ``diagnostics``
    (``game.diagnostic_fields``), both state output ports. The previous plan (warm start and
    fallback) lives in discrete state, so the system itself keeps no run-time data; it holds
    only the pre-built program inside ``game``. No solve happens in an output calc.
    """

    def __init__(self, game, limits: LimitsConfig, dt: float):
        super().__init__()
        self.game = game
        self._limits = limits
        self._dt = dt
        N, T = game.num_agents, game.ocp.horizon
        self._N, self._T = N, T
        self.diagnostic_fields = tuple(game.diagnostic_fields)
        self._joint_state = self.DeclareVectorInputPort("joint_state", STATE_SIZE * N)
        self._command = self.DeclareDiscreteState(INPUT_SIZE * N)
        self._memory = self.DeclareDiscreteState(PlanMemory.empty(N, T).pack())
        self._diagnostics = self.DeclareDiscreteState(len(self.diagnostic_fields))
        self.DeclareStateOutputPort("command", self._command)
        self.DeclareStateOutputPort("diagnostics", self._diagnostics)
        self.DeclarePeriodicDiscreteUpdateEvent(dt, 0.0, self._tick)

    def _tick(self, context, discrete_state):
        start = time.perf_counter()
        x = self._joint_state.Eval(context).reshape(self._N, STATE_SIZE)
        memory = PlanMemory.unpack(context.get_discrete_state(self._memory).value(), self._N, self._T)
        previous = dict(zip(self.diagnostic_fields,
                            context.get_discrete_state(self._diagnostics).value()))
        tick = receding_horizon_tick(x, memory, self._limits, self._dt, self.game.solve)
        failures = previous.get("failures", 0.0) + (0.0 if tick.solved else 1.0)
        values = {
            "game_ms": 1e3 * tick.solution.solve_time if tick.solution else 0.0,
            "total_ms": 1e3 * (time.perf_counter() - start),
            "status": float(tick.solution.status) if tick.solution else 0.0,
            "solved": float(tick.solved),
            "failures": failures,
        }
        discrete_state.get_mutable_vector(self._command).SetFromVector(tick.command.reshape(-1))
        discrete_state.get_mutable_vector(self._memory).SetFromVector(tick.memory.pack())
        discrete_state.get_mutable_vector(self._diagnostics).SetFromVector(
            np.array([values[f] for f in self.diagnostic_fields]))
        return EventStatus.Succeeded()
