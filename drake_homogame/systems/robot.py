"""The simulated robot: a unicycle plant (``dynamics.unicycle_derivatives``)."""

from __future__ import annotations

import numpy as np
from pydrake.systems.framework import BasicVector, LeafSystem

from ..dynamics import INPUT_SIZE, STATE_SIZE, unicycle_derivatives

# The ``status`` output of every plant system: [pose age s, link up, healthy, fault code]
# (codes: drake_homogame.hardware.safety.Fault). A simulated robot is always healthy.
STATUS_SIZE = 4
HEALTHY_STATUS = (0.0, 1.0, 1.0, 0.0)


class UnicycleRobot(LeafSystem):
    """Continuous state [x, y, theta]; input ``command`` [v, omega]; outputs ``state`` and
    ``status`` (always healthy; the same ports as ``JackalInterface``).

    ``state`` is a state output port, so it has no direct feedthrough from the command and a
    controller can close the loop around it.
    """

    def __init__(self, initial_state=(0.0, 0.0, 0.0)):
        super().__init__()
        index = self.DeclareContinuousState(
            BasicVector(np.asarray(initial_state, dtype=float)), 0, 0, STATE_SIZE)
        self._command = self.DeclareVectorInputPort("command", INPUT_SIZE)
        self.DeclareStateOutputPort("state", index)
        self.DeclareVectorOutputPort(
            "status", STATUS_SIZE, lambda context, out: out.SetFromVector(HEALTHY_STATUS),
            prerequisites_of_calc={self.nothing_ticket()})

    def DoCalcTimeDerivatives(self, context, derivatives):
        x = context.get_continuous_state_vector().CopyToVector()
        u = self._command.Eval(context)
        derivatives.get_mutable_vector().SetFromVector(unicycle_derivatives(x, u))
