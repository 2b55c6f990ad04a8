"""FakeJackalLab: an offline rosbridge v2 server that stands in for the robots and the VICON.

The real protocol over a real socket (``websockets``, 127.0.0.1, port 0 by default): clients
``advertise`` and ``publish`` ``geometry_msgs/Twist`` on each robot's ``cmd_vel``; the lab
integrates every robot with the unicycle model (``dynamics.unicycle_step``) at
``physics_rate`` and streams ``geometry_msgs/TransformStamped`` on each VICON topic a client
has ``subscribe``d to, at ``pose_rate``, as vicon_bridge does. Like a Jackal, a robot stops
``command_timeout`` s after its last command. An observed-only agent (no ``cmd_vel``) walks
its scenario script from the moment the first command arrives (so a rehearsal started long
after the rig sees the scenario from its start), or stands.

Fault injection for tests and rehearsals: ``silence`` (an occluded subject: nothing is
published), ``inject_pose`` (the next message of a subject carries that pose: NaN, a jump),
``restart`` (the server goes away and comes back on the same port). ``received`` records
every ``cmd_vel`` with its wall time.
"""

from __future__ import annotations

import dataclasses as dc
import json
import threading
import time
from typing import Optional

import numpy as np

from ..config import LimitsConfig, Scenario, ScriptedConfig
from ..dynamics import unicycle_step
from ..scripted import scripted_command
from .messages import command_from_twist, transform_message

JACKAL_LIMITS = LimitsConfig(v_min=-2.0, v_max=2.0, omega_min=-4.0, omega_max=4.0)  # hardware


@dc.dataclass
class RigBody:
    """One tracked body: a robot (with ``cmd_vel_topic``) or an observed-only agent."""

    name: str
    vicon_topic: str
    pose: np.ndarray
    cmd_vel_topic: str = ""
    script: Optional[ScriptedConfig] = None
    command: np.ndarray = dc.field(default_factory=lambda: np.zeros(2))
    command_time: float = -np.inf
    waypoint: int = 0
    arrived: float = -1.0          # s after the first command when it reached its waypoint
    silent: bool = False
    injected: Optional[np.ndarray] = None


@dc.dataclass
class ReceivedCommand:
    wall_time: float
    topic: str
    v: float
    omega: float


class _Connection:
    def __init__(self, ws):
        self.ws = ws
        self.subscriptions: set[str] = set()
        self.send_lock = threading.Lock()

    def send(self, text: str) -> None:
        with self.send_lock:
            self.ws.send(text)


class FakeJackalLab:
    """A rosbridge-compatible lab on ``host:port`` (port 0: any free port; see ``port``).

    ``fresh_sessions``: a connection after the previous client closed its WebSocket cleanly
    (a run that ended) finds every body back at its start (``homogame rig``: each rehearsal
    starts from the scenario's starts); a reconnect after a dropped link keeps the poses."""

    def __init__(self, bodies: list[RigBody], host: str = "127.0.0.1", port: int = 0,
                 physics_rate: float = 100.0, pose_rate: float = 100.0,
                 command_timeout: float = 0.5, script_limits: LimitsConfig = LimitsConfig(),
                 fresh_sessions: bool = False):
        self.bodies = {b.name: b for b in bodies}
        self.starts = {b.name: b.pose.copy() for b in bodies}
        self.fresh_sessions = fresh_sessions  # a client that closed cleanly ended its session
        self.sessions = 0
        self._session_over = True  # no client yet: the next connection starts a session
        self._closing = False
        self.host, self.port = host, port
        self.physics_rate, self.pose_rate = physics_rate, pose_rate
        self.command_timeout = command_timeout
        self.script_limits = script_limits
        self.received: list[ReceivedCommand] = []
        self.advertised: dict[str, str] = {}
        self.connections_made = 0
        self.first_command: Optional[float] = None  # time.monotonic() of the first cmd_vel
        self._lock = threading.Lock()
        self._connections: list[_Connection] = []
        self._server = None
        self._serve_thread: Optional[threading.Thread] = None
        self._physics: Optional[threading.Thread] = None
        self._stop = threading.Event()

    @classmethod
    def from_scenario(cls, scenario: Scenario, port: Optional[int] = None, **kwargs) -> "FakeJackalLab":
        """Bodies at the agents' starts with the topics of ``scenario.plant``; observed
        agents walk their script. ``port`` defaults to 0 (any free port)."""
        entries = {a.name: a for a in scenario.plant.agents}
        bodies = [RigBody(a.name, entries[a.name].vicon_topic, np.array(a.start, dtype=float),
                          entries[a.name].cmd_vel_topic,
                          a.scripted if not entries[a.name].cmd_vel_topic else None)
                  for a in scenario.agents]
        return cls(bodies, port=0 if port is None else port,
                   script_limits=scenario.limits, **kwargs)

    # ------------------------------------------------------------------ lifecycle
    def start(self) -> int:
        """Serve and simulate; returns the port."""
        self._serve()
        self._stop.clear()
        self._physics = threading.Thread(target=self._simulate, name="rig-physics", daemon=True)
        self._physics.start()
        return self.port

    def _serve(self) -> None:
        from websockets.sync.server import serve

        self._server = serve(self._handle, self.host, self.port, compression="deflate")
        self.port = self._server.socket.getsockname()[1]
        self._serve_thread = threading.Thread(target=self._server.serve_forever,
                                              name="rig-server", daemon=True)
        self._serve_thread.start()

    def _close_server(self) -> None:
        self._closing = True  # connections we drop do not end their client's session
        if self._server is not None:
            self._server.shutdown()
            self._serve_thread.join(timeout=5.0)
            self._server = None
        with self._lock:
            conns, self._connections = self._connections, []
        for c in conns:
            try:
                c.ws.close()
            except Exception:  # noqa: BLE001 - already gone
                pass
        self._closing = False

    def restart(self, downtime: float = 0.5) -> None:
        """Drop every connection, stay away ``downtime`` s, then serve on the same port."""
        self._close_server()
        time.sleep(downtime)
        self._serve()

    def stop(self) -> None:
        self._stop.set()
        if self._physics is not None:
            self._physics.join(timeout=5.0)
        self._close_server()

    def __enter__(self) -> "FakeJackalLab":
        self.start()
        return self

    def __exit__(self, *exc) -> None:
        self.stop()

    # ------------------------------------------------------------------ faults, readings
    def silence(self, name: str, silent: bool = True) -> None:
        """An occluded subject: publish nothing for it (or resume)."""
        self.bodies[name].silent = silent

    def inject_pose(self, name: str, pose) -> None:
        """The next VICON message of ``name`` carries ``pose`` (NaN, a jump); a finite pose
        also moves the body there."""
        pose = np.asarray(pose, dtype=float)
        with self._lock:
            body = self.bodies[name]
            body.injected = pose
            if np.all(np.isfinite(pose)):
                body.pose = pose.copy()

    def pose(self, name: str) -> np.ndarray:
        with self._lock:
            return self.bodies[name].pose.copy()

    def commands(self, topic: str, since: float = -np.inf) -> list[ReceivedCommand]:
        """The cmd_vel messages received on ``topic`` at or after wall time ``since``."""
        with self._lock:
            return [r for r in self.received if r.topic == topic and r.wall_time >= since]

    # ------------------------------------------------------------------ protocol
    def _handle(self, ws) -> None:
        conn = _Connection(ws)
        with self._lock:
            if not self._connections and self._session_over:
                if self.fresh_sessions and self.sessions > 0:
                    self._reset_bodies()
                self.sessions += 1
                self._session_over = False
            self._connections.append(conn)
            self.connections_made += 1
        closed_cleanly = False
        try:
            for raw in ws:
                self._on_message(conn, raw)
            closed_cleanly = not self._closing
        except Exception:  # noqa: BLE001 - a dropped client ends its handler quietly
            pass
        finally:
            with self._lock:
                if conn in self._connections:
                    self._connections.remove(conn)
                if closed_cleanly and not self._connections:
                    self._session_over = True

    def _reset_bodies(self) -> None:
        """A new session (``fresh_sessions``): every body back at its start, at rest, the
        scripted agents waiting for the first command again. Called with the lock held."""
        for name, body in self.bodies.items():
            body.pose = self.starts[name].copy()
            body.command, body.command_time = np.zeros(2), -np.inf
            body.waypoint, body.arrived = 0, -1.0
        self.first_command = None

    def _on_message(self, conn: _Connection, raw) -> None:
        try:
            msg = json.loads(raw)
        except (TypeError, ValueError):
            return
        op, topic = msg.get("op"), msg.get("topic", "")
        if op == "subscribe":
            conn.subscriptions.add(topic)
        elif op == "unsubscribe":
            conn.subscriptions.discard(topic)
        elif op == "advertise":
            self.advertised[topic] = msg.get("type", "")
        elif op == "publish":
            now = time.time()
            u = command_from_twist(msg.get("msg", {}))
            with self._lock:
                if self.first_command is None:
                    self.first_command = time.monotonic()
                self.received.append(ReceivedCommand(now, topic, float(u[0]), float(u[1])))
                for body in self.bodies.values():
                    if body.cmd_vel_topic and body.cmd_vel_topic == topic:
                        body.command = np.where(np.isfinite(u), u, 0.0)
                        body.command_time = time.monotonic()

    def _simulate(self) -> None:
        """Integrate every body at physics_rate; stream poses at pose_rate."""
        period, pose_period = 1.0 / self.physics_rate, 1.0 / self.pose_rate
        last = next_pose = time.monotonic()
        lo, hi = JACKAL_LIMITS.bounds()
        while not self._stop.wait(period):
            now = time.monotonic()
            h, last = now - last, now
            with self._lock:
                for b in self.bodies.values():
                    if b.cmd_vel_topic:
                        fresh = now - b.command_time <= self.command_timeout
                        u = np.clip(b.command, lo, hi) if fresh else np.zeros(2)
                    elif b.script is not None and self.first_command is not None:
                        u, b.waypoint, b.arrived = scripted_command(
                            b.pose, b.script, self.script_limits, b.waypoint, b.arrived,
                            now - self.first_command)
                    else:
                        u = np.zeros(2)
                    b.pose = unicycle_step(b.pose, u, h)
            if now >= next_pose:
                next_pose = now + pose_period
                self._broadcast()

    def _broadcast(self) -> None:
        stamp = time.time()
        with self._lock:
            messages = {}
            for b in self.bodies.values():
                if b.silent:
                    continue
                pose, b.injected = (b.injected if b.injected is not None else b.pose), None
                body = transform_message(pose, stamp, "world", b.name)
                messages[b.vicon_topic] = json.dumps({"op": "publish", "topic": b.vicon_topic,
                                                      "msg": body})
            conns = list(self._connections)
        for c in conns:
            for topic in list(c.subscriptions):
                if topic in messages:
                    try:
                        c.send(messages[topic])
                    except Exception:  # noqa: BLE001 - closed while sending
                        break
