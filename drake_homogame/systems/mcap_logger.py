"""McapLogger: writes each tick's poses, commands, plant status and homotopy class to MCAP."""

from __future__ import annotations

import numpy as np
from pydrake.systems.framework import EventStatus, LeafSystem

from ..dynamics import INPUT_SIZE, STATE_SIZE
from ..hardware.safety import Fault
from ..homotopy.signatures import NAMES
from .jackal import PUBLISH_OFFSET
from .robot import STATUS_SIZE


class McapLogger(LeafSystem):
    """Inputs ``joint_state``, ``command``, ``diagnostics``, ``plant_status``; a publish event
    at dt (after the tick, like the Jackal commands) appends them to ``log`` (McapRunLog)."""

    def __init__(self, scenario, diagnostic_fields, log):
        super().__init__()
        N = scenario.num_agents
        self._names = scenario.agent_names
        self._log = log
        self._fields = {f: m for m, f in enumerate(diagnostic_fields)}
        self._classes = [(f, i, j) for f in diagnostic_fields if f.startswith("class_")
                         for i in self._names for j in self._names if f == f"class_{i}_{j}"]
        self._x = self.DeclareVectorInputPort("joint_state", STATE_SIZE * N)
        self._u = self.DeclareVectorInputPort("command", INPUT_SIZE * N)
        self._d = self.DeclareVectorInputPort("diagnostics", len(diagnostic_fields))
        self._s = self.DeclareVectorInputPort("plant_status", STATUS_SIZE * N)
        self.DeclarePeriodicPublishEvent(scenario.control.dt, PUBLISH_OFFSET, self._write)

    def _write(self, context):
        t, log = float(context.get_time()), self._log
        x = self._x.Eval(context).reshape(-1, STATE_SIZE)
        u = self._u.Eval(context).reshape(-1, INPUT_SIZE)
        s = self._s.Eval(context).reshape(-1, STATUS_SIZE)
        d = self._d.Eval(context)
        for n, name in enumerate(self._names):
            log.write(f"/{name}/pose", "homogame.Pose2D", {"t": t, "x": x[n, 0], "y": x[n, 1], "theta": x[n, 2]})
            log.write(f"/{name}/command", "homogame.Twist2D", {"t": t, "v": u[n, 0], "omega": u[n, 1]})
            log.write(f"/{name}/status", "homogame.PlantStatus", {
                "t": t, "pose_age": s[n, 0], "link_up": bool(s[n, 1]), "healthy": bool(s[n, 2]),
                "fault": Fault(int(s[n, 3])).name})
        if self._classes:
            classes: dict = {}
            for field, i, j in self._classes:
                code = d[self._fields[field]]
                classes.setdefault(i, {})[j] = NAMES[int(code)] if np.isfinite(code) else None
            get = lambda f: float(d[self._fields[f]]) if f in self._fields else None  # noqa: E731
            log.write("/game/homotopy", "homogame.HomotopySelection", {
                "t": t, "selected": int(get("selected")), "feasible": int(get("feasible")),
                "game_ms": get("game_ms"), "total_ms": get("total_ms"), "classes": classes})
        return EventStatus.Succeeded()
