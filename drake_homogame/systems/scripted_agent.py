"""The controller of a scripted ("irrational") agent, in place of the game's command."""

from __future__ import annotations

import numpy as np
from pydrake.systems.framework import EventStatus, LeafSystem

from ..config import LimitsConfig, ScriptedConfig
from ..dynamics import INPUT_SIZE, STATE_SIZE
from ..scripted import scripted_command


class ScriptedAgent(LeafSystem):
    """Input ``state`` (its own pose), output ``command`` held for dt (discrete state); the
    waypoint it heads for and when it reached the one it stands at are discrete state too."""

    def __init__(self, script: ScriptedConfig, limits: LimitsConfig, dt: float):
        super().__init__()
        self._script = script
        self._limits = limits
        self._state = self.DeclareVectorInputPort("state", STATE_SIZE)
        self._command = self.DeclareDiscreteState(INPUT_SIZE)
        self._progress = self.DeclareDiscreteState(np.array([0.0, -1.0]))  # index, arrived
        self.DeclareStateOutputPort("command", self._command)
        self.DeclarePeriodicDiscreteUpdateEvent(dt, 0.0, self._update)

    def _update(self, context, discrete_state):
        index, arrived = context.get_discrete_state(self._progress).value()
        command, index, arrived = scripted_command(self._state.Eval(context), self._script,
                                                   self._limits, int(index), arrived, context.get_time())
        discrete_state.get_mutable_vector(self._command).SetFromVector(command)
        discrete_state.get_mutable_vector(self._progress).SetFromVector([index, arrived])
        return EventStatus.Succeeded()
