"""Hardware safety logic (issue 7), plain numpy: fault codes, the command filter, pose checks.

The fleet (``fleet.py``) applies it; each piece is a pure function or a small class so every
behaviour is tested without a network.
"""

from __future__ import annotations

import enum
import math

import numpy as np

from ..config import LimitsConfig, SafetyConfig
from ..prediction import held_command_clearance


class Fault(enum.IntEnum):
    """Status fault codes. All but ``STALLED`` latch until re-armed."""

    NONE = 0
    STALE_POSE = 1    # a VICON subject sent nothing for longer than safety.pose_timeout
    LINK_LOST = 2     # the rosbridge WebSocket closed
    POSE_JUMP = 3     # a pose moved faster than safety.max_pose_speed
    INVALID_POSE = 4  # a pose with NaN / infinite / missing fields
    STALLED = 5       # the Simulator stopped ticking (not latched: zeros while it lasts)
    SHUTDOWN = 6      # the run ended; zeros were sent


class CommandFilter:
    """One robot's command filter: non-finite -> zero, clamp to limits, rate limit per tick.

    The rate limit bounds the change of v per tick by ``max_linear_acceleration * dt`` when
    speeding up and ``max_linear_deceleration * dt`` when slowing down, and of omega by
    ``max_angular_acceleration * dt``. ``stop()`` records that zero was sent (a fault, the
    watchdog), so motion restarts from rest.
    """

    def __init__(self, limits: LimitsConfig, safety: SafetyConfig, dt: float):
        self.lower, self.upper = limits.bounds()
        self.dv_up = safety.max_linear_acceleration * dt
        self.dv_down = safety.max_linear_deceleration * dt
        self.dw = safety.max_angular_acceleration * dt
        self.previous = np.zeros(2)

    def rate_box(self, previous) -> tuple[np.ndarray, np.ndarray]:
        """(lower, upper), each shaped like ``previous`` (..., 2): the commands the rate limit
        passes unchanged after ``previous``: v within ``dv_up`` of it away from zero (speeding
        up, or from rest either way) and ``dv_down`` towards and past zero; omega within ``dw``."""
        p = np.asarray(previous, dtype=float)
        v0 = p[..., 0]
        lower = np.stack([v0 - np.where(v0 > 0.0, self.dv_down, self.dv_up), p[..., 1] - self.dw], -1)
        upper = np.stack([v0 + np.where(v0 < 0.0, self.dv_down, self.dv_up), p[..., 1] + self.dw], -1)
        return lower, upper

    def __call__(self, command) -> np.ndarray:
        u = np.asarray(command, dtype=float).reshape(2)
        if not np.all(np.isfinite(u)):
            u = np.zeros(2)
        u = np.clip(u, self.lower, self.upper)
        self.previous = np.clip(u, *self.rate_box(self.previous))
        return self.previous.copy()

    def stop(self) -> None:
        self.previous = np.zeros(2)


def pose_fault(pose: np.ndarray, previous: np.ndarray | None, elapsed: float,
               safety: SafetyConfig) -> Fault:
    """The fault a newly received pose raises: INVALID_POSE if not finite, POSE_JUMP if it is
    farther from the previous pose than ``max_pose_speed * elapsed + pose_jump_margin``."""
    if not np.all(np.isfinite(pose)):
        return Fault.INVALID_POSE
    if previous is not None:
        jump = math.hypot(pose[0] - previous[0], pose[1] - previous[1])
        if jump > safety.max_pose_speed * max(elapsed, 0.0) + safety.pose_jump_margin:
            return Fault.POSE_JUMP
    return Fault.NONE


def ahead_within(pose: np.ndarray, positions: np.ndarray, distance: float) -> np.ndarray:
    """(M,) bool: which of ``positions`` (M, >= 2) are closer than ``distance`` (centre to
    centre) and in the robot's forward half-plane."""
    delta = np.asarray(positions, dtype=float)[:, :2] - pose[:2]
    ahead = delta @ np.array([math.cos(pose[2]), math.sin(pose[2])]) > 0.0
    return ahead & (np.hypot(delta[:, 0], delta[:, 1]) < distance)


def blocks_forward_motion(pose: np.ndarray, others: np.ndarray, stop_distance: float) -> bool:
    """True when another agent is closer than ``stop_distance`` (centre to centre) and ahead
    of the robot (in its forward half-plane), so driving forward would close in on it."""
    if len(others) == 0:
        return False
    return bool(np.any(ahead_within(pose, others, stop_distance)))


def closes_in(d_move: np.ndarray, d_stay: np.ndarray, min_distance: float) -> np.ndarray:
    """(M,) bool, from ``held_command_clearance`` of the command and of standing still: the
    command brings the robot closer than ``min_distance`` to an agent we don't command and
    closer than standing still would: the motion, not the other agent, closes the gap."""
    return (d_move < min_distance) & (d_move < d_stay - 1e-6)


DRIVE_AWAY_GAIN = 0.05  # m: how much farther than standing a robot must keep from a walker ahead


class RobotSafetyFilter:
    """One robot's full command filter, the same in simulation and on hardware: the
    ``CommandFilter`` (finite, clamped, rate-limited), then v = 0 (it may still turn; no rate
    limit on it) when another robot is ahead closer than ``stop_distance``
    (``blocks_forward_motion``), when an agent we don't command is, unless the command keeps
    the robot DRIVE_AWAY_GAIN farther from it than standing still would over ``check_time``,
    or when the command would drive into such an agent, predicted at its estimated velocity
    (``closes_in``). ``last_stop``: "", "proximity" or "predicted"."""

    def __init__(self, limits: LimitsConfig, safety: SafetyConfig, dt: float, collision_distance: float):
        self.filter = CommandFilter(limits, safety, dt)
        self.safety, self.dt = safety, dt
        self.min_distance = collision_distance + safety.check_margin
        self.last_stop = ""

    def __call__(self, command, pose: np.ndarray, others: np.ndarray,
                 predicted: tuple | None = None) -> np.ndarray:
        """``others`` (M, >= 2): the other agents' poses, those in ``predicted`` left out;
        ``predicted``: (positions, velocities) of the agents we don't command, or None (no
        such check). A walker who walks at a robot walks into it if it stands: the robot may
        drive away, but not merely as badly (a walker head-on reaches it either way)."""
        u = self.filter(command)
        self.last_stop = ""
        if u[0] != 0.0 and blocks_forward_motion(pose, others, self.safety.stop_distance):
            self.last_stop = "proximity"
        elif u[0] != 0.0 and predicted is not None and len(predicted[0]):
            positions = np.asarray(predicted[0], float)
            near = ahead_within(pose, positions, self.safety.stop_distance)
            d_move, d_stay = held_command_clearance(pose, [u, np.zeros(2)], positions, predicted[1],
                                                    self.dt, self.safety.check_time)
            if np.any(near & (d_move < d_stay + DRIVE_AWAY_GAIN)):
                self.last_stop = "proximity"
            elif np.any(~near & closes_in(d_move, d_stay, self.min_distance)):
                self.last_stop = "predicted"
        if self.last_stop:
            u[0] = self.filter.previous[0] = 0.0
        return u

    def stop(self) -> None:
        self.filter.stop()
