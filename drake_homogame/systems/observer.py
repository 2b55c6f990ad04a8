"""TickObserver: the base of the systems that look at every tick (McapLogger, MeshcatRunVisualizer)."""

from __future__ import annotations

import numpy as np
from pydrake.common.value import Value
from pydrake.systems.framework import EventStatus, LeafSystem

from ..dynamics import STATE_SIZE
from ..prediction import Roles
from ..view import TickView, tick_view
from .jackal import PUBLISH_OFFSET


class TickObserver(LeafSystem):
    """Inputs ``joint_state``, ``diagnostics`` and, where the diagram has them, the planner's
    ``plan`` and the controller's ``plan_prediction``; a publish event at dt, just after the
    tick (like the Jackal commands), calls ``publish(context)``. Computes nothing the
    controller needs."""

    def __init__(self, scenario, diagnostic_fields):
        super().__init__()
        self._scenario = scenario
        N, c = scenario.num_agents, scenario.control
        self._fields = {f: m for m, f in enumerate(diagnostic_fields)}
        self._x = self.DeclareVectorInputPort("joint_state", STATE_SIZE * N)
        self._d = self.DeclareVectorInputPort("diagnostics", len(diagnostic_fields))
        self._plan = self.DeclareAbstractInputPort("plan", Value[object](None))
        players = len(Roles.of(scenario).players)
        self._prediction = self.DeclareVectorInputPort("plan_prediction", 1 + players * (c.horizon + 1) * 2)
        self.DeclarePeriodicPublishEvent(c.dt, PUBLISH_OFFSET, self._on_tick)
        self._diagnostics = None  # (time, the diagnostics port's value)

    def diagnostic(self, context, field: str) -> float:
        """This tick's diagnostic ``field`` (NaN if the controller has none); the port is read
        once a tick (``_on_tick``), not once a field."""
        m = self._fields.get(field)
        if m is None:
            return np.nan
        if self._diagnostics is None or self._diagnostics[0] != context.get_time():
            self._diagnostics = (context.get_time(), self._d.Eval(context))
        return float(self._diagnostics[1][m])

    def view(self, context) -> TickView:
        """What this tick shows (``view.tick_view``)."""
        plan = self._plan.Eval(context) if self._plan.HasValue(context) else None
        prediction = self._prediction.Eval(context) if self._prediction.HasValue(context) else None
        return tick_view(self._scenario, context.get_time(), self._x.Eval(context), plan, prediction,
                         self.diagnostic(context, "selected"))

    def _on_tick(self, context):
        self.publish(context)
        return EventStatus.Succeeded()

    def publish(self, context) -> None:
        raise NotImplementedError
