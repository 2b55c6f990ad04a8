"""JackalFleet: the rosbridge link to the robots, the fault latch and the watchdog (issue 7).

One rosbridge v2 WebSocket (roslibpy, asyncio transport: restartable within one process)
carries every robot's ``geometry_msgs/Twist`` on its ``cmd_vel`` topic and every VICON
subject's ``geometry_msgs/TransformStamped``. Threads and what they do:

* roslibpy's loop thread runs the pose callbacks: they store the newest pose and check it
  (``safety.pose_fault``); a bad pose latches a fault and sends zeros at once.
* the Simulator's thread calls ``send_command`` from the ``JackalInterface`` publish events
  and reads poses and status in output calcs (memory only, no network I/O).
* the watchdog thread latches a stale pose or a lost link, sends zeros while the Simulator
  does not tick, and performs an operator's re-arm request.

Nothing is published while the link is down: roslibpy queues publishes made while
disconnected and flushes them on reconnect, so ``_publish`` refuses when disconnected, and a
command that did get queued (the link dropped between the check and the send) is dropped at
flush time when it is older than one control period.
"""

from __future__ import annotations

import dataclasses as dc
import os
import signal
import socket
import sys
import threading
import time
from typing import Optional

import numpy as np

from ..config import Scenario
from ..prediction import VelocityEstimate
from .messages import pose_from_transform, twist_message
from .safety import Fault, RobotSafetyFilter, pose_fault

STATUS_FIELDS = ("pose_age", "link_up", "healthy", "fault")  # the interface's status output
SHUTDOWN_ZEROS = 3           # zero commands sent at shutdown, SHUTDOWN_SPACING s apart
SHUTDOWN_SPACING = 0.05


class FleetError(RuntimeError):
    """The robots cannot be driven (no server, no poses); the message is one line."""


@dc.dataclass
class _Agent:
    name: str
    vicon_topic: str
    cmd_vel_topic: str
    filter: Optional[RobotSafetyFilter]
    pose: Optional[np.ndarray] = None
    received: float = -np.inf      # time.monotonic() of the newest pose
    poses: int = 0
    last_sent: np.ndarray = dc.field(default_factory=lambda: np.zeros(2))
    topic: object = None           # roslibpy.Topic of cmd_vel
    subscription: object = None    # roslibpy.Topic of the VICON subject
    velocity: Optional[VelocityEstimate] = None  # an observed agent's, from its VICON poses
    velocity_time: float = -np.inf  # time.monotonic() of the pose ``velocity`` last took


class JackalFleet:
    """The robots of ``scenario.plant``: connect, read poses, send safe commands, stop.

    Use as a context manager: leaving it (normally, by an exception or Ctrl-C) sends zeros to
    every robot and closes the link. ``log`` (an ``McapRunLog``) records the VICON poses, the
    commands actually sent and the faults.
    """

    def __init__(self, scenario: Scenario, log=None):
        if scenario.plant is None:
            raise ValueError("scenario has no plant section")
        self.plant = plant = scenario.plant
        self.dt = scenario.control.dt
        self.safety = scenario.safety_settings()
        limits = plant.limits or scenario.limits
        entries = {a.name: a for a in plant.agents}
        self.agents = {}
        for agent in scenario.agents:  # scenario order
            e = entries[agent.name]
            flt = (RobotSafetyFilter(limits, self.safety, self.dt, 2 * scenario.simulation.robot_radius)
                   if e.cmd_vel_topic else None)
            p = scenario.prediction
            self.agents[agent.name] = _Agent(
                agent.name, e.vicon_topic, e.cmd_vel_topic, flt,
                velocity=None if e.cmd_vel_topic else VelocityEstimate(1, p.velocity_filter, p.max_speed))
        self.log = log
        self._lock = threading.RLock()
        self._ros = None
        self._watchdog: Optional[threading.Thread] = None
        self._stop = threading.Event()
        self._rearm_requested = threading.Event()
        self.running = False
        self.fault = Fault.NONE
        self.fault_detail = ""
        self.stalled = False
        self._last_tick = time.monotonic()
        self._last_stall_zero = -np.inf
        self.counters = {"sent": 0, "withheld_disconnected": 0, "dropped_stale": 0,
                         "faults": 0, "stall_zeros": 0, "proximity_stops": 0}

    # ------------------------------------------------------------------ connection
    @property
    def link_up(self) -> bool:
        return self._ros is not None and bool(self._ros.is_connected)

    def connect(self) -> "JackalFleet":
        """Open the WebSocket, advertise cmd_vel, subscribe to VICON; wait for every pose.

        Raises FleetError (one line) when the server or a subject does not answer within
        ``plant.connect_timeout``."""
        import roslibpy
        from roslibpy.comm.comm_asyncio import AsyncioRosBridgeClientFactory

        p = self.plant
        where = f"ws://{p.host}:{p.port}"
        try:  # a clear error for the common case, before roslibpy starts retrying
            socket.create_connection((p.host, p.port), timeout=p.connect_timeout).close()
        except OSError as exc:
            raise FleetError(f"plant: no rosbridge server at {where}: {exc.strerror or exc}") from None
        AsyncioRosBridgeClientFactory.set_initial_delay(p.reconnect_delay)
        AsyncioRosBridgeClientFactory.set_max_delay(max(p.reconnect_delay, 2.0))
        self._ros = ros = roslibpy.Ros(p.host, p.port, transport="asyncio")
        ros.on("close", self._on_close)
        if not self._wait(lambda: ros.is_connected, p.connect_timeout):
            self.close()
            raise FleetError(f"plant: rosbridge at {where} did not complete the WebSocket handshake "
                             f"within {p.connect_timeout} s")
        for a in self.agents.values():
            if a.cmd_vel_topic:
                a.topic = roslibpy.Topic(ros, a.cmd_vel_topic, "geometry_msgs/Twist")
                a.topic.advertise()
            a.subscription = roslibpy.Topic(ros, a.vicon_topic, "geometry_msgs/TransformStamped")
            a.subscription.subscribe(lambda msg, a=a: self._on_pose(a, msg))
        if not self._wait(lambda: all(a.poses for a in self.agents.values()), p.connect_timeout):
            missing = [f"{a.name} ({a.vicon_topic})" for a in self.agents.values() if not a.poses]
            self.close()
            raise FleetError(f"plant.agents: no VICON pose within {p.connect_timeout} s from "
                             + ", ".join(missing))
        return self

    @staticmethod
    def _wait(condition, timeout: float) -> bool:
        deadline = time.monotonic() + timeout
        while not condition():
            if time.monotonic() > deadline:
                return False
            time.sleep(0.01)
        return True

    def _on_close(self, _proto=None) -> None:
        if self.running:
            self._latch(Fault.LINK_LOST, "the rosbridge WebSocket closed")

    # ------------------------------------------------------------------ poses
    def _on_pose(self, agent: _Agent, msg) -> None:
        """roslibpy's thread: keep the newest pose; a NaN or a jump latches a fault."""
        now = time.monotonic()
        pose = pose_from_transform(msg)
        with self._lock:
            fault = pose_fault(pose, agent.pose, now - agent.received, self.safety)
            if fault == Fault.INVALID_POSE:
                self._latch(fault, f"{agent.name}: pose {pose.tolist()} from {agent.vicon_topic}")
                return  # keep the last valid pose
            if fault == Fault.POSE_JUMP and agent.pose is not None:
                jump = float(np.hypot(*(pose[:2] - agent.pose[:2])))
                self._latch(fault, f"{agent.name}: moved {jump:.2f} m in {now - agent.received:.3f} s")
            if agent.velocity is not None and fault == Fault.NONE and now - agent.velocity_time >= self.dt:
                # one pose a control period, as the diagram's AgentPredictor samples them (a
                # burst of messages delayed by load would make a difference quotient of noise)
                agent.velocity.update(pose[None, :2], now - agent.velocity_time)
                agent.velocity_time = now
            agent.pose, agent.received = pose, now
            agent.poses += 1
        if self.log is not None:
            self.log.write(f"/{agent.name}/vicon", "homogame.Pose2D",
                           {"t": self.log.now(), "x": pose[0], "y": pose[1], "theta": pose[2]})

    def pose(self, name: str) -> np.ndarray:
        """The newest valid pose [x, y, theta] of agent ``name`` (memory only)."""
        with self._lock:
            a = self.agents[name]
            return a.pose.copy() if a.pose is not None else np.full(3, np.nan)

    def status(self, name: str) -> np.ndarray:
        """[pose age s, link up, healthy, fault code] of agent ``name`` (memory only)."""
        with self._lock:
            age = time.monotonic() - self.agents[name].received
            link = self.link_up
            code = self.fault if self.fault != Fault.NONE else (Fault.STALLED if self.stalled else Fault.NONE)
            healthy = code == Fault.NONE and link and age <= self.safety.pose_timeout
            return np.array([age, float(link), float(healthy), float(code)])

    # ------------------------------------------------------------------ commands
    def start(self) -> None:
        """Arm: clear faults, start the watchdog. Call right before the Simulator starts."""
        with self._lock:
            self.fault, self.fault_detail, self.stalled = Fault.NONE, "", False
            self._last_tick = time.monotonic()
            for a in self.agents.values():
                if a.filter is not None:
                    a.filter.stop()
                if a.velocity is not None:  # no velocity from before a fault survives re-arming
                    a.velocity.reset()
                    a.velocity_time = -np.inf
            self.running = True
        self._stop.clear()
        self._watchdog = threading.Thread(target=self._watch, name="jackal-watchdog", daemon=True)
        self._watchdog.start()

    def tick(self) -> None:
        """The Simulator advanced (called by every JackalInterface publish event)."""
        self._last_tick = time.monotonic()

    def send_command(self, name: str, command) -> Optional[np.ndarray]:
        """Filter (``safety.RobotSafetyFilter``: clamp, rate limit, the proximity stop, the
        observed agents predicted at the velocity estimated from their VICON poses) and
        publish robot ``name``'s command; zero while a fault is latched or the fleet is not
        running. Returns what was sent (None: observed agent or link down)."""
        self.tick()
        with self._lock:
            a = self.agents[name]
            if a.filter is None:
                return None
            if self.running and self.fault == Fault.NONE:
                seen = [b for b in self.agents.values() if b is not a and b.pose is not None]
                robots = [b.pose for b in seen if b.velocity is None]
                people = [b for b in seen if b.velocity is not None]
                predicted = ((np.array([b.pose[:2] for b in people]),
                              np.array([b.velocity.velocity[0] for b in people])) if people else None)
                u = a.filter(command, a.pose, np.array(robots).reshape(-1, 3), predicted)
                if a.filter.last_stop:
                    self.counters["proximity_stops"] += 1
            else:
                a.filter.stop()
                u = np.zeros(2)
            self.stalled = False
            return u if self._publish(a, u) else None

    def _publish(self, a: _Agent, u: np.ndarray) -> bool:
        if not self.link_up:
            self.counters["withheld_disconnected"] += 1
            return False
        import roslibpy

        message = roslibpy.Message({"op": "publish", "topic": a.cmd_vel_topic,
                                    "msg": twist_message(u[0], u[1])})
        created, max_age = time.monotonic(), self.dt

        def send(proto):
            if time.monotonic() - created > max_age:  # queued across a reconnect: stale
                self.counters["dropped_stale"] += 1
            else:
                proto.send_ros_message(message)
            return proto

        self._ros.factory.on_ready(send)
        a.last_sent = u
        self.counters["sent"] += 1
        if self.log is not None:
            self.log.write(f"/{a.name}/cmd_vel", "homogame.Twist2D",
                           {"t": self.log.now(), "v": u[0], "omega": u[1]})
        return True

    def _send_zeros(self) -> None:
        with self._lock:
            for a in self.agents.values():
                if a.filter is not None:
                    a.filter.stop()
                    self._publish(a, np.zeros(2))

    def _latch(self, fault: Fault, detail: str) -> None:
        """Record the first fault, send zeros at once; later faults keep the first cause."""
        with self._lock:
            first = self.fault == Fault.NONE
            if first:
                self.fault, self.fault_detail = fault, detail
                self.counters["faults"] += 1
            self._send_zeros()
        if first:
            self._log_fault(int(fault), fault.name, detail)

    def _log_fault(self, code: int, name: str, detail: str) -> None:
        """A record on the MCAP log's ``/faults`` channel (latches, STALLED, REARMED, SHUTDOWN)."""
        if self.log is not None:
            self.log.write("/faults", "homogame.Fault",
                           {"t": self.log.now(), "code": code, "name": name, "detail": detail})

    # ------------------------------------------------------------------ watchdog, re-arm
    def _watch(self) -> None:
        period = 1.0 / self.safety.watchdog_rate
        while not self._stop.wait(period):
            now = time.monotonic()
            if self._rearm_requested.is_set():
                self._rearm_requested.clear()
                ok, why = self.rearm()
                print(f"[jackal] re-arm: {why}", flush=True)
            if not self.running:
                continue
            if not self.link_up:
                self._latch(Fault.LINK_LOST, "the rosbridge WebSocket is down")
            for a in self.agents.values():
                age = now - a.received
                if age > self.safety.pose_timeout:
                    self._latch(Fault.STALE_POSE, f"{a.name}: no pose from {a.vicon_topic} for {age:.2f} s")
            if now - self._last_tick > self.safety.watchdog_periods * self.dt:
                with self._lock:
                    if not self.stalled:
                        self._log_fault(int(Fault.STALLED), "STALLED",
                                        f"no Simulator tick for {now - self._last_tick:.2f} s")
                    self.stalled = True
                    if now - self._last_stall_zero >= self.dt:
                        self._last_stall_zero = now
                        self.counters["stall_zeros"] += 1
                        self._send_zeros()

    def request_rearm(self) -> None:
        """Ask the watchdog thread to re-arm (safe from a signal handler)."""
        self._rearm_requested.set()

    def rearm(self) -> tuple[bool, str]:
        """Clear a latched fault if the link is up and every pose is fresh; motion restarts
        from rest (the rate limiter starts at zero)."""
        with self._lock:
            if not self.link_up:
                return False, "refused: the rosbridge link is down"
            now = time.monotonic()
            for a in self.agents.values():
                if a.pose is None or now - a.received > self.safety.pose_timeout:
                    return False, f"refused: no fresh pose from {a.name} ({a.vicon_topic})"
            previous = self.fault
            self.fault, self.fault_detail = Fault.NONE, ""
            for a in self.agents.values():
                if a.filter is not None:
                    a.filter.stop()
        self._log_fault(0, "REARMED", previous.name)
        return True, f"re-armed (was {previous.name})"

    # ------------------------------------------------------------------ shutdown
    def shutdown(self) -> None:
        """Stop: zeros to every robot (a few times, if the link is up), watchdog off."""
        with self._lock:
            was_running, self.running = self.running, False
            if self.fault == Fault.NONE:
                self.fault, self.fault_detail = Fault.SHUTDOWN, "the run ended"
        self._stop.set()
        if self._watchdog is not None and self._watchdog is not threading.current_thread():
            self._watchdog.join(timeout=1.0)
        if self._ros is not None:
            for _ in range(SHUTDOWN_ZEROS):
                self._send_zeros()
                time.sleep(SHUTDOWN_SPACING)
        if was_running:
            self._log_fault(int(Fault.SHUTDOWN), "SHUTDOWN", "zeros sent")

    def close(self) -> None:
        """Shut down and close the WebSocket (no reconnect attempts afterwards)."""
        self.shutdown()
        ros, self._ros = self._ros, None
        if ros is None:
            return
        factory = ros.factory
        try:
            if ros.is_connected:
                ros.close()
        except Exception:  # noqa: BLE001 - closing a dead link must not mask the run's outcome
            pass
        factory._stop = True  # roslibpy's asyncio factory: no further reconnect attempts

    def __enter__(self) -> "JackalFleet":
        return self

    def __exit__(self, *exc) -> None:
        self.close()


def operator_rearm(fleet: JackalFleet):
    """SIGUSR1 (``kill -USR1 PID``) and Enter on a terminal ask ``fleet`` to re-arm (the
    watchdog thread does it); returns the function that undoes this."""
    if threading.current_thread() is not threading.main_thread() or not hasattr(signal, "SIGUSR1"):
        return lambda: None
    previous = signal.signal(signal.SIGUSR1, lambda *_: fleet.request_rearm())
    if sys.stdin is not None and sys.stdin.isatty():
        def read_lines():
            for _line in sys.stdin:
                fleet.request_rearm()
        threading.Thread(target=read_lines, name="rearm-console", daemon=True).start()
        print(f"[jackal] running; after a fault press Enter (or kill -USR1 {os.getpid()}) "
              "to re-arm", flush=True)
    return lambda: signal.signal(signal.SIGUSR1, previous)
