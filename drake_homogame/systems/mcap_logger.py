"""McapLogger: writes each tick's poses, commands, plant status and homotopy class to MCAP, and
the tick's scene on Foxglove's well-known channels (``foxglove_scene``)."""

from __future__ import annotations

import numpy as np
from foxglove.messages import Timestamp

from ..dynamics import INPUT_SIZE, STATE_SIZE
from ..foxglove_scene import foxglove_messages
from ..hardware.safety import Fault
from ..homotopy.signatures import NAMES
from .observer import TickObserver
from .robot import STATUS_SIZE


class McapLogger(TickObserver):
    """A TickObserver with inputs ``command`` and ``plant_status`` too; each tick appends them
    to ``log`` (McapRunLog)."""

    def __init__(self, scenario, diagnostic_fields, log):
        super().__init__(scenario, diagnostic_fields)
        N = scenario.num_agents
        self._names = scenario.agent_names
        self._log = log
        self._classes = [(f, i, j) for f in diagnostic_fields if f.startswith("class_")
                         for i in self._names for j in self._names if f == f"class_{i}_{j}"]
        self._u = self.DeclareVectorInputPort("command", INPUT_SIZE * N)
        self._s = self.DeclareVectorInputPort("plant_status", STATUS_SIZE * N)

    def publish(self, context) -> None:
        t, log = float(context.get_time()), self._log
        x = self._x.Eval(context).reshape(-1, STATE_SIZE)
        u = self._u.Eval(context).reshape(-1, INPUT_SIZE)
        s = self._s.Eval(context).reshape(-1, STATUS_SIZE)
        for n, name in enumerate(self._names):
            log.write(f"/{name}/pose", "homogame.Pose2D", {"t": t, "x": x[n, 0], "y": x[n, 1], "theta": x[n, 2]})
            log.write(f"/{name}/command", "homogame.Twist2D", {"t": t, "v": u[n, 0], "omega": u[n, 1]})
            log.write(f"/{name}/status", "homogame.PlantStatus", {
                "t": t, "pose_age": s[n, 0], "link_up": bool(s[n, 1]), "healthy": bool(s[n, 2]),
                "fault": Fault(int(s[n, 3])).name})
        if self._classes:
            classes: dict = {}
            for field, i, j in self._classes:
                code = self.diagnostic(context, field)
                classes.setdefault(i, {})[j] = NAMES[int(code)] if np.isfinite(code) else None
            get = lambda f: self.diagnostic(context, f) if f in self._fields else None  # noqa: E731
            log.write("/game/homotopy", "homogame.HomotopySelection", {
                "t": t, "selected": int(get("selected")), "feasible": int(get("feasible")),
                "game_ms": get("game_ms"), "total_ms": get("total_ms"), "classes": classes})
        stamp_ns = log.stamp_ns(t)
        stamp = Timestamp(stamp_ns // 10**9, stamp_ns % 10**9)
        for topic, message in foxglove_messages(self._scenario, self.view(context), stamp,
                                                self._scenario.control.dt):
            log.write_foxglove(topic, message, t)
