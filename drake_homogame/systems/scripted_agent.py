"""The controller of a scripted ("irrational") agent, in place of the game's command."""

from __future__ import annotations

import numpy as np
from pydrake.systems.framework import EventStatus, LeafSystem

from ..config import LimitsConfig, ScriptedConfig
from ..dynamics import INPUT_SIZE, STATE_SIZE
from ..scripted import scripted_command


class ScriptedAgent(LeafSystem):
    """Input ``state`` (its own pose), output ``command`` held for dt (discrete state)."""

    def __init__(self, script: ScriptedConfig, limits: LimitsConfig, dt: float):
        super().__init__()
        self._waypoints = np.asarray(script.waypoints, dtype=float)
        self._speed = float(script.speed)
        self._limits = limits
        self._state = self.DeclareVectorInputPort("state", STATE_SIZE)
        self._command = self.DeclareDiscreteState(INPUT_SIZE)
        self._index = self.DeclareDiscreteState(1)
        self.DeclareStateOutputPort("command", self._command)
        self.DeclarePeriodicDiscreteUpdateEvent(dt, 0.0, self._update)

    def _update(self, context, discrete_state):
        index = int(context.get_discrete_state(self._index).GetAtIndex(0))
        command, index = scripted_command(self._state.Eval(context), self._waypoints, index,
                                          self._speed, self._limits)
        discrete_state.get_mutable_vector(self._command).SetFromVector(command)
        discrete_state.get_mutable_vector(self._index).SetAtIndex(0, index)
        return EventStatus.Succeeded()
