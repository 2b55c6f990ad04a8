"""HomotopyPlanner: Algorithms 1 and 2 as a Drake system."""

from __future__ import annotations

import numpy as np
from pydrake.common.value import Value
from pydrake.systems.framework import EventStatus, LeafSystem

from ..config import Scenario
from ..dynamics import STATE_SIZE
from ..homotopy import HomotopyPlan, homotopy_plan


class HomotopyPlanner(LeafSystem):
    """Input ``joint_state`` (3N); output ``plan`` (a frozen ``HomotopyPlan`` with Pi_top).

    A periodic *unrestricted* update every dt writes the plan into abstract state, so a
    discrete-update controller at the same instant reads this tick's plan (DESIGN.md section
    3); the output is a state output port, with no direct feedthrough.
    """

    def __init__(self, scenario: Scenario, pool=None):
        """``pool``: worker processes to plan the agents on (the homotopy game's, when
        ``game.parallel_candidates`` > 0; see ``homotopy.planner.plan_all``)."""
        super().__init__()
        self._scenario = scenario
        self._pool = pool
        self._N = scenario.num_agents
        self._goals = np.array([a.goal for a in scenario.agents], dtype=float)
        self._step = scenario.control.v_ref * scenario.control.dt
        self._joint_state = self.DeclareVectorInputPort("joint_state", STATE_SIZE * self._N)
        empty = HomotopyPlan((), (), 0, 0.0, 0.0)
        self._plan = self.DeclareAbstractState(Value[object](empty))
        self.DeclareStateOutputPort("plan", self._plan)
        self.DeclarePeriodicUnrestrictedUpdateEvent(scenario.control.dt, 0.0, self._update)

    def _update(self, context, state):
        x = self._joint_state.Eval(context).reshape(self._N, STATE_SIZE)
        s = self._scenario
        plan = homotopy_plan(x[:, :2], self._goals, s.planner, s.prefilter, self._step, s.control.dt,
                             self._pool)
        state.get_mutable_abstract_state(int(self._plan)).set_value(plan)
        return EventStatus.Succeeded()
