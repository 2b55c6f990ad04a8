"""PotentialGameMpc: a receding-horizon potential game as a Drake system."""

from __future__ import annotations

import time

import numpy as np
from pydrake.common.value import Value
from pydrake.systems.framework import EventStatus, LeafSystem

from ..dynamics import INPUT_SIZE, STATE_SIZE
from ..game.mpc import plan_from_next_tick


class PotentialGameMpc(LeafSystem):
    """Periodic discrete update every dt: one ``game.step``. A game that ``starts_ahead`` (the
    homotopy game with a worker process) also gets a periodic unrestricted update at the same
    instant, run before the planner's: ``game.start_ahead`` hands its plan-free solve to the
    worker, whose answer the tick takes for the same inputs (no state changes).

    Inputs ``joint_state`` (3N), ``velocities`` (2N, the AgentPredictor's; unconnected: the
    predicted agents stand still), ``applied_command`` (2N, the SafetyFilter's last command,
    for ``game.plan_rate_limits``; unconnected: no filter) and, for games that need it, ``plan``
    (the HomotopyPlanner's Pi_top, abstract). Outputs ``command`` (2N, zero-order hold) and ``diagnostics``
    (``game.diagnostic_fields``), both state output ports, and ``plan_prediction`` (the applied
    plan from the next tick on, for the planner; computed from the state only). The game's memory (previous plan,
    warm starts, previous homotopy class) lives in discrete state, so the system keeps no
    run-time data; ``game`` holds only the pre-built program (and the solve it started ahead
    of a tick). No solve in an output calc.
    """

    def __init__(self, game, dt: float):
        super().__init__()
        self.game = game
        N = self._N = game.num_agents
        self.diagnostic_fields = tuple(game.diagnostic_fields)
        self._cumulative = [self.diagnostic_fields.index(f) for f in game.cumulative_fields]
        self._joint_state = self.DeclareVectorInputPort("joint_state", STATE_SIZE * N)
        self._plan = (self.DeclareAbstractInputPort("plan", Value[object](None))
                      if game.needs_plan else None)
        # the AgentPredictor's velocity estimates (2N), for the predicted agents (optional)
        self._velocities = self.DeclareVectorInputPort("velocities", 2 * N)
        self._applied = self.DeclareVectorInputPort("applied_command", INPUT_SIZE * N)
        self._command = self.DeclareDiscreteState(INPUT_SIZE * N)
        self._memory = self.DeclareDiscreteState(game.initial_memory())
        self._diagnostics = self.DeclareDiscreteState(len(self.diagnostic_fields))
        self.DeclareStateOutputPort("command", self._command)
        self.DeclareStateOutputPort("diagnostics", self._diagnostics)
        T, P = game.horizon, game.num_players
        # [valid, positions (P, T+1, 2)]: the players' applied plan from the next tick on, for
        # the planner's predictions of them (computed from the state alone: no feedthrough)
        self.DeclareVectorOutputPort(
            "plan_prediction", 1 + P * (T + 1) * 2, self._calc_plan_prediction,
            prerequisites_of_calc={self.discrete_state_ticket(self._memory)})
        self.DeclarePeriodicDiscreteUpdateEvent(dt, 0.0, self._tick)
        if getattr(game, "starts_ahead", False):
            # at the same instant, before the tick: the unrestricted updates come first, and
            # this one before the planner's (the diagram adds the controller first)
            self.DeclarePeriodicUnrestrictedUpdateEvent(dt, 0.0, self._start_ahead)

    def _calc_plan_prediction(self, context, output):
        plan = plan_from_next_tick(self.game.plan_memory(context.get_discrete_state(self._memory).value()))
        if plan is None:
            output.SetFromVector(np.zeros(output.size()))
        else:
            output.SetFromVector(np.concatenate([[1.0], plan.reshape(-1)]))

    def _inputs(self, context):
        """The joint state (N, 3), the velocities (N, 2) or None, the applied commands (N, 2)
        or None, and the game's memory."""
        x = self._joint_state.Eval(context).reshape(self._N, STATE_SIZE)
        velocities = (self._velocities.Eval(context).reshape(self._N, 2)
                      if self._velocities.HasValue(context) else None)
        applied = (self._applied.Eval(context).reshape(self._N, INPUT_SIZE)
                   if self._applied.HasValue(context) else None)
        return x, velocities, applied, context.get_discrete_state(self._memory).value()

    def _start_ahead(self, context, state):
        """``game.start_ahead``: a worker starts on the tick's plan-free solve while the planner
        plans; the tick takes its answer only for the same inputs. No state changes."""
        x, velocities, applied, memory = self._inputs(context)
        self.game.start_ahead(x, memory, velocities, applied)
        return EventStatus.Succeeded()

    def _tick(self, context, discrete_state):
        start = time.perf_counter()
        x, velocities, applied, memory = self._inputs(context)
        plan = self._plan.Eval(context) if self._plan is not None else None
        command, memory, diag = self.game.step(x, memory, plan, velocities, applied)
        diag["total_ms"] = 1e3 * (time.perf_counter() - start) + diag.get("planner_ms", 0.0) \
            + diag.get("prefilter_ms", 0.0)
        values = np.array([diag[f] for f in self.diagnostic_fields])
        previous = context.get_discrete_state(self._diagnostics).value()
        values[self._cumulative] += previous[self._cumulative]
        discrete_state.get_mutable_vector(self._command).SetFromVector(command.reshape(-1))
        discrete_state.get_mutable_vector(self._memory).SetFromVector(memory)
        discrete_state.get_mutable_vector(self._diagnostics).SetFromVector(values)
        return EventStatus.Succeeded()
