"""MCAP run logs (issue 7): JSON messages on JSON-schema channels, which Foxglove reads directly,
and (issue 18) Foxglove's well-known protobuf messages for its 3D panel (``foxglove_scene``).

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

    def stamp_ns(self, t: float) -> int:
        """The log time [ns] of a message at ``t``."""
        return self._origin_ns + int(round(t * 1e9))

    def write(self, topic: str, schema: str, message: dict) -> None:
        """Append ``message`` (with its ``t`` [s]) on ``topic``; ignored once closed."""
        t = float(message.get("t", self.now()))
        data = json.dumps({k: _finite(float(v) if hasattr(v, "dtype") else v)
                           for k, v in message.items()}).encode()
        body = {"type": "object", "title": schema, "properties": {"t": _NUMBER, **SCHEMAS[schema]}}
        self._add(topic, schema, "jsonschema", lambda: json.dumps(body).encode(), "json", data, t)

    def write_foxglove(self, topic: str, message, t: float) -> None:
        """Append a ``foxglove.messages`` message (protobuf, its schema from the SDK) at ``t`` [s]."""
        schema = type(message).get_schema()
        self._add(topic, schema.name, schema.encoding, lambda: bytes(schema.data), schema.encoding,
                  message.encode(), t)

    def _add(self, topic: str, schema: str, schema_encoding: str, schema_data, encoding: str,
             data: bytes, t: float) -> None:
        with self._lock:
            if self.closed:
                return
            channel = self._channels.get(topic)
            if channel is None:
                if schema not in self._schemas:
                    self._schemas[schema] = self._writer.register_schema(
                        name=schema, encoding=schema_encoding, data=schema_data())
                channel = self._channels[topic] = self._writer.register_channel(
                    topic=topic, message_encoding=encoding, schema_id=self._schemas[schema])
            stamp = self.stamp_ns(t)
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


def _protobuf_decoder(schema):
    """A function bytes -> dict for a protobuf channel, from the FileDescriptorSet in its
    schema (as Foxglove reads it; needs the ``protobuf`` package)."""
    from google.protobuf import descriptor_pb2, descriptor_pool, json_format, message_factory

    pool = descriptor_pool.DescriptorPool()
    for file in descriptor_pb2.FileDescriptorSet.FromString(schema.data).file:
        pool.Add(file)
    cls = message_factory.GetMessageClass(pool.FindMessageTypeByName(schema.name))
    return lambda data: json_format.MessageToDict(cls.FromString(data))


def read_mcap(path: str | Path, foxglove: bool = False) -> dict[str, list[dict]]:
    """Every message of an MCAP run log, decoded: topic -> list of dicts, in log-time order.
    The JSON channels only, unless ``foxglove`` (then the protobuf ones too, decoded with
    their own schemas: needs the ``protobuf`` package)."""
    from mcap.reader import make_reader

    out: dict[str, list[dict]] = {}
    decoders: dict = {}
    with open(path, "rb") as f:
        for schema, channel, message in make_reader(f).iter_messages(log_time_order=True):
            if channel.message_encoding == "json":
                out.setdefault(channel.topic, []).append(json.loads(message.data))
            elif foxglove and channel.message_encoding == "protobuf":
                if schema.id not in decoders:
                    decoders[schema.id] = _protobuf_decoder(schema)
                out.setdefault(channel.topic, []).append(decoders[schema.id](message.data))
    return out
