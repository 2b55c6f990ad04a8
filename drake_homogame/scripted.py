"""Scripted ("irrational") agents (DESIGN.md section 5): follow waypoints at a set speed with
unicycle kinematics, ignoring everyone else."""

from __future__ import annotations

import numpy as np

from .config import LimitsConfig
from .dynamics import wrap_angle

WAYPOINT_TOLERANCE = 0.1  # m: a waypoint closer than this counts as passed
HEADING_GAIN = 2.0        # 1/s: omega = gain * heading error, clipped to the bounds


def scripted_command(state: np.ndarray, waypoints: np.ndarray, index: int, speed: float,
                     limits: LimitsConfig) -> tuple[np.ndarray, int]:
    """Command [v, omega] toward waypoint ``index``, and the index of the next waypoint.

    Speed is scaled by cos(heading error) so the agent turns before it drives; after the last
    waypoint it stops. ``speed`` is the script's own and is not clipped to v_max.
    """
    while index < len(waypoints) and np.hypot(*(waypoints[index] - state[:2])) < WAYPOINT_TOLERANCE:
        index += 1
    if index >= len(waypoints):
        return np.zeros(2), index
    delta = waypoints[index] - state[:2]
    err = float(wrap_angle(np.arctan2(delta[1], delta[0]) - state[2]))
    omega = float(np.clip(HEADING_GAIN * err, limits.omega_min, limits.omega_max))
    v = speed * max(np.cos(err), 0.0)
    return np.array([v, omega]), index
