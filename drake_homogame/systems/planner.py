"""HomotopyPlanner: Algorithms 1 and 2 as a Drake system."""

from __future__ import annotations

import numpy as np
from pydrake.common.value import Value
from pydrake.systems.framework import EventStatus, LeafSystem

from ..config import Scenario
from ..dynamics import STATE_SIZE
from ..prediction import Roles
from ..homotopy import HomotopyPlan, plan_for_players
from ..homotopy.planner import warm_up


class HomotopyPlanner(LeafSystem):
    """Input ``joint_state`` (3N) and, optionally, the controller's ``plan_prediction``;
    output ``plan`` (a frozen ``HomotopyPlan`` with Pi_top). With ``planner.others:
    predicted`` each agent sees the others where it will meet them
    (``homotopy.predicted_encounters``: the players by their last plan, else straight lines).

    A periodic *unrestricted* update every dt writes the plan into abstract state, so a
    discrete-update controller at the same instant reads this tick's plan (DESIGN.md section
    3); the output is a state output port, with no direct feedthrough.
    """

    def __init__(self, scenario: Scenario, pool=None):
        """``pool``: worker processes to plan the agents on (the homotopy game's, when
        ``game.parallel_candidates`` > 0; see ``homotopy.planner.plan_all``)."""
        super().__init__()
        warm_up()  # the planner's compiled kernels: before the first tick, not in it
        self._scenario = scenario
        self._pool = pool
        self._N = scenario.num_agents
        self._goals = np.array([a.goal for a in scenario.agents], dtype=float)
        self._step = scenario.control.v_ref * scenario.control.dt
        self._joint_state = self.DeclareVectorInputPort("joint_state", STATE_SIZE * self._N)
        self._horizon = scenario.control.horizon
        self._roles = Roles.of(scenario)  # Algorithm 1 for the players; the predicted are obstacles
        P = len(self._roles.players)
        # the controller's plan_prediction: [valid, players' positions (P, T+1, 2)]
        self._plan_prediction = self.DeclareVectorInputPort(
            "plan_prediction", 1 + P * (self._horizon + 1) * 2)
        self._velocities = self.DeclareVectorInputPort("velocities", 2 * self._N)  # AgentPredictor's
        empty = HomotopyPlan((), (), 0, 0.0, 0.0)
        self._plan = self.DeclareAbstractState(Value[object](empty))
        self.DeclareStateOutputPort("plan", self._plan)
        self.DeclarePeriodicUnrestrictedUpdateEvent(scenario.control.dt, 0.0, self._update)

    def _update(self, context, state):
        x = self._joint_state.Eval(context).reshape(self._N, STATE_SIZE)
        s = self._scenario
        played = None  # the players' last plan
        if self._plan_prediction.HasValue(context):
            v = self._plan_prediction.Eval(context)
            if v[0] > 0.5:
                played = v[1:].reshape(len(self._roles.players), self._horizon + 1, 2)
        velocities = (self._velocities.Eval(context).reshape(self._N, 2)
                      if self._velocities.HasValue(context) else np.zeros((self._N, 2)))
        plan = plan_for_players(x[:, :2], self._goals, s, self._roles, played, velocities, self._pool)
        state.get_mutable_abstract_state(int(self._plan)).set_value(plan)
        return EventStatus.Succeeded()
