"""AgentPredictor: the velocity estimate of every agent, for the controllers' predictions."""

from __future__ import annotations

from pydrake.systems.framework import EventStatus, LeafSystem

from ..config import Scenario
from ..dynamics import STATE_SIZE
from ..prediction import VelocityEstimate


class AgentPredictor(LeafSystem):
    """Input ``joint_state`` (3N); output ``velocities`` (2N): each agent's filtered velocity
    (``prediction.VelocityEstimate``), a state output port updated every dt, so the planner,
    the games and NH-ORCA read the same estimate (from the poses up to the previous tick).
    The same system serves simulation and hardware (VICON poses)."""

    def __init__(self, scenario: Scenario):
        super().__init__()
        N = self._N = scenario.num_agents
        p = scenario.prediction
        self._dt = scenario.control.dt
        self._estimate = VelocityEstimate(N, p.velocity_filter, p.max_speed)
        self._joint_state = self.DeclareVectorInputPort("joint_state", STATE_SIZE * N)
        self._memory = self.DeclareDiscreteState(self._estimate.as_vector())
        self._velocities = self.DeclareDiscreteState(2 * N)
        self.DeclareStateOutputPort("velocities", self._velocities)
        self.DeclarePeriodicDiscreteUpdateEvent(self._dt, 0.0, self._update)

    def _update(self, context, discrete_state):
        estimate = self._estimate.load(context.get_discrete_state(self._memory).value())
        x = self._joint_state.Eval(context).reshape(self._N, STATE_SIZE)
        velocities = estimate.update(x[:, :2], self._dt)
        discrete_state.get_mutable_vector(self._memory).SetFromVector(estimate.as_vector())
        discrete_state.get_mutable_vector(self._velocities).SetFromVector(velocities.reshape(-1))
        return EventStatus.Succeeded()
