"""JackalInterface: a real robot (or a VICON-tracked person) in place of a UnicycleRobot."""

from __future__ import annotations

from pydrake.systems.framework import EventStatus, LeafSystem

from ..dynamics import INPUT_SIZE, STATE_SIZE
from .robot import STATUS_SIZE

# Publish events at t run before the discrete updates at t (Drake handles a step's updates at
# its start and its publishes at its end), so the command of the tick at t goes out at
# t + PUBLISH_OFFSET: right after the solve, with no period of latency.
PUBLISH_OFFSET = 1e-3


class JackalInterface(LeafSystem):
    """The ports of ``UnicycleRobot``: input ``command`` [v, omega], outputs ``state``
    [x, y, theta] (the newest VICON pose) and ``status`` [pose age, link up, healthy, fault].

    Output calcs only read the fleet's memory; the command is filtered and published in a
    periodic publish event at dt (``JackalFleet.send_command``). For an observed-only agent
    the command is ignored and nothing is sent.
    """

    def __init__(self, fleet, name: str, dt: float):
        super().__init__()
        self._fleet, self._name = fleet, name
        self._commanded = bool(fleet.agents[name].cmd_vel_topic)
        self._command = self.DeclareVectorInputPort("command", INPUT_SIZE)
        fresh = {self.time_ticket()}  # re-read each new time, never a feedthrough of command
        self.DeclareVectorOutputPort(
            "state", STATE_SIZE, lambda c, out: out.SetFromVector(fleet.pose(name)),
            prerequisites_of_calc=fresh)
        self.DeclareVectorOutputPort(
            "status", STATUS_SIZE, lambda c, out: out.SetFromVector(fleet.status(name)),
            prerequisites_of_calc=fresh)
        self.DeclarePeriodicPublishEvent(dt, PUBLISH_OFFSET, self._publish)

    def _publish(self, context):
        if self._commanded:
            self._fleet.send_command(self._name, self._command.Eval(context))
        else:
            self._fleet.tick()
        return EventStatus.Succeeded()
