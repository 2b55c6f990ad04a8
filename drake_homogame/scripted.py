"""Scripted ("irrational") agents (DESIGN.md section 5): follow waypoints at a set speed with
unicycle kinematics, ignoring everyone else; optionally stand a while at a waypoint."""

from __future__ import annotations

import numpy as np

from .config import LimitsConfig, ScriptedConfig
from .dynamics import wrap_angle

WAYPOINT_TOLERANCE = 0.1  # m: a waypoint closer than this counts as reached
HEADING_GAIN = 2.0        # 1/s: omega = gain * heading error, clipped to the turn rate


def scripted_command(state: np.ndarray, script: ScriptedConfig, limits: LimitsConfig,
                     index: int, arrived: float, now: float) -> tuple[np.ndarray, int, float]:
    """Command [v, omega] toward waypoint ``index``, the index of the next waypoint, and when
    the agent reached the waypoint it stands at (``arrived``, -1: none) at time ``now`` [s].

    Speed is scaled by cos(heading error) so the agent turns before it drives; omega is
    clipped to ``script.turn_rate`` (default the limits). At a waypoint with a wait it stands
    for that long; after the last waypoint it stops. ``speed`` is not clipped to v_max.
    """
    waypoints = np.asarray(script.waypoints, dtype=float)
    while index < len(waypoints) and np.hypot(*(waypoints[index] - state[:2])) < WAYPOINT_TOLERANCE:
        wait = script.waits[index] if index < len(script.waits) else 0.0
        if wait > 0.0:
            arrived = now if arrived < 0.0 else arrived
            if now - arrived < wait - 1e-9:
                return np.zeros(2), index, arrived
        index, arrived = index + 1, -1.0
    if index >= len(waypoints):
        return np.zeros(2), index, arrived
    delta = waypoints[index] - state[:2]
    err = float(wrap_angle(np.arctan2(delta[1], delta[0]) - state[2]))
    lo, hi = ((limits.omega_min, limits.omega_max) if script.turn_rate is None
              else (-script.turn_rate, script.turn_rate))
    omega = float(np.clip(HEADING_GAIN * err, lo, hi))
    v = script.speed * max(np.cos(err), 0.0)
    return np.array([v, omega]), index, arrived
