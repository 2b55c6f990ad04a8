"""SafetyFilter: the robots' command filter between the controller and the plant, the same
for simulated robots and real Jackals."""

from __future__ import annotations

import numpy as np
from pydrake.systems.framework import EventStatus, LeafSystem

from ..config import Scenario
from ..dynamics import INPUT_SIZE, STATE_SIZE
from ..hardware.safety import RobotSafetyFilter

# The filter runs right after the controller's tick at t (its discrete update at t is seen
# from t + offset on) and before a JackalInterface publishes (at t + 1 ms).
FILTER_OFFSET = 0.5e-3


class SafetyFilter(LeafSystem):
    """Inputs ``command`` (2N, the controller's), ``joint_state`` (3N), ``velocities`` (2N, the
    AgentPredictor's); output ``command`` (2N, discrete state): per driven robot
    ``hardware.safety.RobotSafetyFilter`` (rate limits, proximity stop, no driving into an agent
    we don't command), zeros for the others; ``stops`` (2): proximity and predicted stops so far.
    """

    def __init__(self, scenario: Scenario):
        super().__init__()
        N = self._N = scenario.num_agents
        dt = scenario.control.dt
        self._driven = np.flatnonzero(scenario.game_driven())
        self._others = ~np.array(scenario.game_driven())  # the agents we don't command
        limits = scenario.plant.limits if scenario.plant is not None and scenario.plant.limits else scenario.limits
        self._filters = [RobotSafetyFilter(limits, scenario.safety_settings(), dt,
                                           2.0 * scenario.simulation.robot_radius) for _ in self._driven]
        self._command_in = self.DeclareVectorInputPort("command", INPUT_SIZE * N)
        self._joint_state = self.DeclareVectorInputPort("joint_state", STATE_SIZE * N)
        self._velocities = self.DeclareVectorInputPort("velocities", 2 * N)
        self._command = self.DeclareDiscreteState(INPUT_SIZE * N)
        self._stops = self.DeclareDiscreteState(2)
        self.DeclareStateOutputPort("command", self._command)
        self.DeclareStateOutputPort("stops", self._stops)
        self.DeclarePeriodicDiscreteUpdateEvent(dt, FILTER_OFFSET, self._update)

    def _update(self, context, discrete_state):
        N = self._N
        commands = self._command_in.Eval(context).reshape(N, INPUT_SIZE)
        x = self._joint_state.Eval(context).reshape(N, STATE_SIZE)
        v = (self._velocities.Eval(context).reshape(N, 2) if self._velocities.HasValue(context)
             else np.zeros((N, 2)))
        previous = context.get_discrete_state(self._command).value().reshape(N, INPUT_SIZE)
        stops = context.get_discrete_state(self._stops).value().copy()
        out = np.zeros((N, INPUT_SIZE))
        for n, f in zip(self._driven, self._filters):
            f.filter.previous = previous[n].copy()  # the rate limit's memory lives in the Context
            others = x[(np.arange(N) != n) & ~self._others]  # those we don't command: ``predicted``
            predicted = (x[self._others, :2], v[self._others]) if self._others.any() else None
            out[n] = f(commands[n], x[n], others, predicted)
            stops += (f.last_stop == "proximity", f.last_stop == "predicted")
        discrete_state.get_mutable_vector(self._command).SetFromVector(out.reshape(-1))
        discrete_state.get_mutable_vector(self._stops).SetFromVector(stops)
        return EventStatus.Succeeded()
