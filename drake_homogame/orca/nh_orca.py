"""Non-holonomic ORCA (Alonso-Mora, Breitenmoser, Rufli, Beardsley, Siegwart, DARS 2010).

Each unicycle plans a *holonomic* velocity u with ORCA, using the effective radius
r_eff = r_ORCA + E, and tracks it with the law of the NH-ORCA paper: with theta_H the angle of
u relative to the heading,

    omega = clip(theta_H / T_t, omega_min, omega_max),
    v     = clip(|u| theta_H sin(theta_H) / (2 (1 - cos(theta_H))), v_min, v_max)   (v = |u| at 0).

A holonomic velocity is allowed only if the unicycle, applying that law every dt, stays within E
of the holonomic trajectory; the largest allowed speed per relative angle is found offline by
simulating the closed loop (``allowed_speeds``), and the allowed set is turned into a convex
polygon inside it (``allowed_polygon``: the convex hull of the boundary, scaled down until it
fits). The polygon, rotated by each robot's heading, enters ORCA's linear program as hard
half-planes.

Our addition: robots meeting in a crossing get boxed in, ORCA's feasible wedge pointing
away from their goals, and stop for good (u = 0: no turn either). A boxed-in robot then
prefers a velocity turned right by KEEP_RIGHT (keep right: the crossing becomes a
roundabout); if even that leaves no allowed forward velocity, it turns in place (v = 0)
toward the velocity ORCA would give a holonomic robot, which opens the polygon where it is
safe.
"""

from __future__ import annotations

import dataclasses as dc
import math
from functools import lru_cache

import numpy as np
from scipy.spatial import ConvexHull

from ..config import LimitsConfig, OrcaConfig
from ..dynamics import unicycle_step, wrap_angle
from .orca import orca_velocity

ANGLES = 72            # relative angles sampled for the allowed set
SIM_TIME = 6.0         # s of closed-loop tracking simulated per sample
STUCK_SPEED = 0.02     # fraction of v_max below which a robot counts as boxed in
KEEP_RIGHT = math.radians(45.0)  # turn of the preferred velocity of a boxed-in robot


def tracking_command(theta_h, speed_h, tracking_time: float, limits: LimitsConfig):
    """(v, omega) of the NH-ORCA tracking law for relative angle theta_h and speed |u|."""
    theta_h = np.asarray(theta_h, dtype=float)
    small = np.abs(theta_h) < 1e-6
    safe = np.where(small, 1.0, theta_h)
    factor = np.where(small, 1.0, safe * np.sin(safe) / (2.0 * (1.0 - np.cos(safe))))
    v = np.clip(speed_h * factor, limits.v_min, limits.v_max)
    omega = np.clip(theta_h / tracking_time, limits.omega_min, limits.omega_max)
    return v, omega


def tracking_error(theta_h: np.ndarray, speed_h: np.ndarray, tracking_time: float,
                   limits: LimitsConfig, dt: float) -> np.ndarray:
    """Largest distance between the unicycle (law applied every dt) and the holonomic path."""
    theta_h = np.asarray(theta_h, dtype=float)
    speed_h = np.broadcast_to(np.asarray(speed_h, dtype=float), theta_h.shape)
    state = np.zeros(theta_h.shape + (3,))
    direction = np.stack([np.cos(theta_h), np.sin(theta_h)], axis=-1)
    worst = np.zeros(theta_h.shape)
    for k in range(1, int(round(SIM_TIME / dt)) + 1):
        rel = wrap_angle(theta_h - state[..., 2])
        v, w = tracking_command(rel, speed_h, tracking_time, limits)
        state = unicycle_step(state, np.stack([v, w], axis=-1), dt)
        target = speed_h[..., None] * (k * dt) * direction
        worst = np.maximum(worst, np.linalg.norm(state[..., :2] - target, axis=-1))
    return worst


def allowed_speeds(config: OrcaConfig, limits: LimitsConfig, dt: float) -> tuple[np.ndarray, np.ndarray]:
    """Relative angles (ANGLES,) and the largest |u| at each with tracking error <= E."""
    theta = np.linspace(-np.pi, np.pi, ANGLES, endpoint=False)
    E, T_t = config.tracking_error, config.tracking_time
    top_ok = tracking_error(theta, np.full(ANGLES, limits.v_max), T_t, limits, dt) <= E
    lo, hi = np.zeros(ANGLES), np.full(ANGLES, limits.v_max)   # speed 0 is always tracked
    for _ in range(25):
        mid = 0.5 * (lo + hi)
        ok = tracking_error(theta, mid, T_t, limits, dt) <= E
        lo, hi = np.where(ok, mid, lo), np.where(ok, hi, mid)
    return theta, np.where(top_ok, limits.v_max, lo)


@dc.dataclass(frozen=True)
class AllowedPolygon:
    """Convex polygon (robot frame, x forward), CCW vertices, inside the allowed velocity set."""

    vertices: np.ndarray

    def contains(self, u: np.ndarray, tol: float = 1e-9) -> bool:
        a = self.vertices
        b = np.roll(a, -1, axis=0)
        cross = (b[:, 0] - a[:, 0]) * (u[1] - a[:, 1]) - (b[:, 1] - a[:, 1]) * (u[0] - a[:, 0])
        return bool(np.all(cross >= -tol))

    def lines(self, heading: float) -> list:
        """ORCA-style lines (point, direction; allowed side on the left) in the world frame."""
        c, s = math.cos(heading), math.sin(heading)
        R = np.array([[c, -s], [s, c]])
        world = self.vertices @ R.T
        out = []
        for a, b in zip(world, np.roll(world, -1, axis=0)):
            d = b - a
            n = float(np.hypot(*d))
            out.append(((float(a[0]), float(a[1])), (float(d[0] / n), float(d[1] / n))))
        return out


def allowed_polygon(config: OrcaConfig, limits: LimitsConfig, dt: float) -> AllowedPolygon:
    """The convex inner approximation of the allowed holonomic velocities (computed offline)."""
    return _allowed_polygon_cached(config.tracking_error, config.tracking_time, limits.v_min,
                                   limits.v_max, limits.omega_min, limits.omega_max, dt)


@lru_cache(maxsize=8)
def _allowed_polygon_cached(E, T_t, v_min, v_max, w_min, w_max, dt) -> AllowedPolygon:
    limits = LimitsConfig(v_min, v_max, w_min, w_max)
    config = OrcaConfig(tracking_error=E, tracking_time=T_t)
    theta, speed = allowed_speeds(config, limits, dt)
    boundary = speed[:, None] * np.column_stack([np.cos(theta), np.sin(theta)])
    points = np.vstack([boundary, [[0.0, 0.0]]])
    hull = points[ConvexHull(points).vertices]  # CCW
    # Scale the hull down until its whole boundary lies inside the (star-shaped) allowed set.
    dense = np.vstack([a + t * (b - a) for a, b in zip(hull, np.roll(hull, -1, axis=0))
                       for t in np.linspace(0.0, 1.0, 50, endpoint=False)])
    r = np.hypot(dense[:, 0], dense[:, 1])
    ang = np.arctan2(dense[:, 1], dense[:, 0])
    allowed = np.interp(ang, theta, speed, period=2 * np.pi)
    moving = r > 1e-9
    scale = min(1.0, float(np.min(allowed[moving] / r[moving]))) if moving.any() else 1.0
    return AllowedPolygon(hull * scale)


def preferred_velocities(positions: np.ndarray, goals: np.ndarray, v_max: float,
                         slow_radius: float, perturbation: float, rng) -> np.ndarray:
    """Toward each goal at v_max, slowing within ``slow_radius``; plus a tiny seeded random
    vector (< ``perturbation``) that breaks the symmetric deadlocks of ORCA, as RVO2's
    examples do."""
    d = goals - positions
    dist = np.linalg.norm(d, axis=1)
    speed = v_max * np.minimum(1.0, dist / slow_radius)
    pref = np.where(dist[:, None] > 1e-9, d / np.maximum(dist, 1e-9)[:, None] * speed[:, None], 0.0)
    angle = rng.uniform(0.0, 2 * np.pi, len(positions))
    mag = rng.uniform(0.0, perturbation, len(positions))
    return pref + mag[:, None] * np.column_stack([np.cos(angle), np.sin(angle)])


def roundabout_velocities(positions: np.ndarray, centre: np.ndarray, circulating: np.ndarray,
                          speed: float, lane: float, preferred: np.ndarray) -> np.ndarray:
    """Preferred velocities (N, 2) round a roundabout at ``centre``: a circulating agent
    moves counter-clockwise (keeping the centre on its left, as in right-hand traffic) at
    ``speed``, steered toward the circle of radius ``lane``; the others keep ``preferred``
    (N, 2)."""
    rel = positions - centre
    r = np.maximum(np.hypot(rel[:, 0], rel[:, 1]), 1e-9)
    radial = rel / r[:, None]
    tangent = np.column_stack([-radial[:, 1], radial[:, 0]])
    direction = tangent + np.clip(lane - r, -1.0, 1.0)[:, None] * radial
    direction /= np.hypot(direction[:, 0], direction[:, 1])[:, None]
    return np.where(np.asarray(circulating, bool)[:, None], speed * direction, preferred)


def nh_orca_commands(states: np.ndarray, velocities: np.ndarray, goals: np.ndarray,
                     config: OrcaConfig, limits: LimitsConfig, dt: float, rng, preferred=None):
    """One NH-ORCA step for every agent: holonomic velocities (N, 2), commands (N, 2) and
    the number of agents whose ORCA half-planes were infeasible. ``preferred``: a function
    of the goal-directed preferred velocities (N, 2) giving the ones to use
    (``roundabout_velocities``); default those."""
    polygon = allowed_polygon(config, limits, dt)
    positions = states[:, :2]
    N = len(states)
    pref = preferred_velocities(positions, goals, limits.v_max, config.slow_radius,
                                config.perturbation, rng)
    if preferred is not None:
        pref = preferred(pref)
    radii = np.full(N, config.radius + config.tracking_error)
    holonomic = np.zeros((N, 2))
    commands = np.zeros((N, 2))
    infeasible = 0
    stuck = STUCK_SPEED * limits.v_max
    c, s_ = math.cos(-KEEP_RIGHT), math.sin(-KEEP_RIGHT)
    for i in range(N):
        lines = polygon.lines(states[i, 2])

        def solve(preferred, hard=lines):
            return orca_velocity(i, positions, velocities, radii, preferred, limits.v_max,
                                 config.time_horizon, dt, config.neighbor_dist,
                                 config.max_neighbors, hard_lines=hard)

        u, feasible = solve(pref)
        if np.hypot(*u) < stuck and np.hypot(*pref[i]) > stuck:
            # Boxed in (ORCA's local minimum: its feasible wedge points away from the goal).
            # Keep right: prefer a velocity turned right by KEEP_RIGHT, the convention that
            # turns a crossing into a roundabout.
            biased = pref.copy()
            biased[i] = (c * pref[i, 0] - s_ * pref[i, 1], s_ * pref[i, 0] + c * pref[i, 1])
            u, feasible = solve(biased)
            if np.hypot(*u) < stuck:
                # Every allowed (forward) velocity is still unsafe: turn in place (v = 0)
                # toward the velocity a holonomic robot would take.
                free, _ = solve(biased, hard=())
                if np.hypot(*free) > stuck:
                    rel = float(wrap_angle(math.atan2(free[1], free[0]) - states[i, 2]))
                    _, w = tracking_command(rel, 0.0, config.tracking_time, limits)
                    infeasible += not feasible
                    commands[i] = (float(np.clip(0.0, limits.v_min, limits.v_max)), float(w))
                    continue
        infeasible += not feasible
        holonomic[i] = u
        speed = float(np.hypot(*u))
        rel = float(wrap_angle(math.atan2(u[1], u[0]) - states[i, 2])) if speed > 1e-9 else 0.0
        v, w = tracking_command(rel, speed, config.tracking_time, limits)
        commands[i] = (float(v), float(w))
    return holonomic, commands, infeasible
