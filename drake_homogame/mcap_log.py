"""MCAP run logs (issue 7): JSON messages on JSON-schema channels, which Foxglove reads directly.

Topics: ``/<agent>/pose`` (the joint state each tick), ``/<agent>/command`` (the controller's
command), ``/<agent>/status`` (plant status), ``/game/homotopy`` (the selected joint class);
on hardware also ``/<agent>/vicon`` (every VICON pose), ``/<agent>/cmd_vel`` (what was sent
after the safety filter) and ``/faults``. Every message carries ``t``, seconds since the log
was opened; its MCAP log time is the wall clock at the log's opening plus ``t``.
"""

from __future__ import annotations

import json
import math
import threading
import time
from pathlib import Path

_NUMBER = {"type": "number"}
SCHEMAS = {
    "homogame.Pose2D": {"x": _NUMBER, "y": _NUMBER, "theta": _NUMBER},
    "homogame.Twist2D": {"v": _NUMBER, "omega": _NUMBER},
    "homogame.PlantStatus": {"pose_age": _NUMBER, "link_up": {"type": "boolean"},
                             "healthy": {"type": "boolean"}, "fault": {"type": "string"}},
    "homogame.HomotopySelection": {
        "selected": {"type": "integer"}, "feasible": {"type": "integer"},
        "game_ms": _NUMBER, "total_ms": _NUMBER,
        "classes": {"type": "object", "description": "agent -> other agent -> CW | S | CCW",
                    "additionalProperties": {"type": "object",
                                             "additionalProperties": {"type": "string"}}}},
    "homogame.Fault": {"code": {"type": "integer"}, "name": {"type": "string"},
                       "detail": {"type": "string"}},
}


def _finite(value):
    """JSON has no NaN: non-finite numbers become null."""
    if isinstance(value, float) and not math.isfinite(value):
        return None
    if isinstance(value, dict):
        return {k: _finite(v) for k, v in value.items()}
    return value


class McapRunLog:
    """A thread-safe MCAP writer; ``close()`` (also on leaving a ``with``) finishes the file."""

    def __init__(self, path: str | Path):
        from mcap.writer import Writer

        self.path = Path(path)
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self._file = open(self.path, "wb")
        self._writer = Writer(self._file)
        self._writer.start(profile="", library="drake_homogame")
        self._lock = threading.Lock()
        self._schemas: dict[str, int] = {}
        self._channels: dict[str, int] = {}
        self._origin_ns = time.time_ns()
        self._start = time.monotonic()
        self.closed = False
        self.messages = 0

    def now(self) -> float:
        """Seconds since the log was opened (the ``t`` of messages written off the Simulator)."""
        return time.monotonic() - self._start

    def write(self, topic: str, schema: str, message: dict) -> None:
        """Append ``message`` (with its ``t`` [s]) on ``topic``; ignored once closed."""
        t = float(message.get("t", self.now()))
        data = json.dumps({k: _finite(float(v) if hasattr(v, "dtype") else v)
                           for k, v in message.items()}).encode()
        with self._lock:
            if self.closed:
                return
            channel = self._channels.get(topic)
            if channel is None:
                if schema not in self._schemas:
                    body = {"type": "object", "title": schema,
                            "properties": {"t": _NUMBER, **SCHEMAS[schema]}}
                    self._schemas[schema] = self._writer.register_schema(
                        name=schema, encoding="jsonschema", data=json.dumps(body).encode())
                channel = self._channels[topic] = self._writer.register_channel(
                    topic=topic, message_encoding="json", schema_id=self._schemas[schema])
            stamp = self._origin_ns + int(t * 1e9)
            self._writer.add_message(channel_id=channel, log_time=stamp, data=data,
                                     publish_time=stamp)
            self.messages += 1

    def close(self) -> None:
        with self._lock:
            if self.closed:
                return
            self.closed = True
            try:
                self._writer.finish()
            finally:
                self._file.close()

    def __enter__(self) -> "McapRunLog":
        return self

    def __exit__(self, *exc) -> None:
        self.close()


def read_mcap(path: str | Path) -> dict[str, list[dict]]:
    """Every message of an MCAP run log, decoded: topic -> list of dicts, in log-time order."""
    from mcap.reader import make_reader

    out: dict[str, list[dict]] = {}
    with open(path, "rb") as f:
        for _schema, channel, message in make_reader(f).iter_messages(log_time_order=True):
            out.setdefault(channel.topic, []).append(json.loads(message.data))
    return out
