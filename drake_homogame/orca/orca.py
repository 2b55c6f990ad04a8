"""Holonomic ORCA (van den Berg, Guy, Lin, Manocha 2011), a port of RVO2's agent-agent part.

Per agent: one ORCA half-plane (a directed line; the allowed side is on its left) from every
neighbour for time horizon tau, then the velocity closest to the preferred one inside their
intersection and the speed circle: RVO2's 2-D incremental linear program (``linear_program2``)
and, when the half-planes are infeasible, its fallback ``linear_program3``, the velocity that
least violates them. ``hard_lines`` (placed first, never relaxed; RVO2 uses them for static
obstacles) carry NH-ORCA's allowed-velocity polygon.

Neighbours are taken in order of distance, up to ``max_neighbors`` within ``neighbor_dist``,
as RVO2's kd-tree returns them, so results match RVO2 line for line.
"""

from __future__ import annotations

import math
from typing import Sequence

import numpy as np

EPS = 1e-5  # RVO_EPSILON




def _det(a, b) -> float:
    return a[0] * b[1] - a[1] * b[0]


def _dot(a, b) -> float:
    return a[0] * b[0] + a[1] * b[1]


def orca_lines(position, velocity, radius, neighbors: Sequence, tau: float, dt: float) -> list:
    """ORCA lines (point, direction) of one agent; ``neighbors``: (position, velocity, radius)."""
    lines = []
    inv_tau = 1.0 / tau
    px, py = position
    vx, vy = velocity
    for (ox, oy), (ovx, ovy), orad in neighbors:
        rp = (ox - px, oy - py)
        rv = (vx - ovx, vy - ovy)
        dist_sq = rp[0] ** 2 + rp[1] ** 2
        r = radius + orad
        r_sq = r * r
        if dist_sq > r_sq:
            w = (rv[0] - inv_tau * rp[0], rv[1] - inv_tau * rp[1])
            w_len_sq = w[0] ** 2 + w[1] ** 2
            dot1 = _dot(w, rp)
            if dot1 < 0.0 and dot1 * dot1 > r_sq * w_len_sq:
                w_len = math.sqrt(w_len_sq)
                unit_w = (w[0] / w_len, w[1] / w_len)
                direction = (unit_w[1], -unit_w[0])
                k = r * inv_tau - w_len
                u = (k * unit_w[0], k * unit_w[1])
            else:
                leg = math.sqrt(dist_sq - r_sq)
                if _det(rp, w) > 0.0:
                    direction = ((rp[0] * leg - rp[1] * r) / dist_sq, (rp[0] * r + rp[1] * leg) / dist_sq)
                else:
                    direction = (-(rp[0] * leg + rp[1] * r) / dist_sq, -(-rp[0] * r + rp[1] * leg) / dist_sq)
                dot2 = _dot(rv, direction)
                u = (dot2 * direction[0] - rv[0], dot2 * direction[1] - rv[1])
        else:
            inv_dt = 1.0 / dt
            w = (rv[0] - inv_dt * rp[0], rv[1] - inv_dt * rp[1])
            w_len = math.sqrt(w[0] * w[0] + w[1] * w[1])
            unit_w = (w[0] / w_len, w[1] / w_len)
            direction = (unit_w[1], -unit_w[0])
            k = r * inv_dt - w_len
            u = (k * unit_w[0], k * unit_w[1])
        lines.append(((vx + 0.5 * u[0], vy + 0.5 * u[1]), direction))
    return lines


def _linear_program1(lines, n, radius, opt, direction_opt):
    point, direction = lines[n]
    dot = _dot(point, direction)
    disc = dot * dot + radius * radius - _dot(point, point)
    if disc < 0.0:
        return None
    sq = math.sqrt(disc)
    t_left, t_right = -dot - sq, -dot + sq
    for i in range(n):
        pi, di = lines[i]
        denom = _det(direction, di)
        numer = _det(di, (point[0] - pi[0], point[1] - pi[1]))
        if abs(denom) <= EPS:
            if numer < 0.0:
                return None
            continue
        t = numer / denom
        if denom >= 0.0:
            t_right = min(t_right, t)
        else:
            t_left = max(t_left, t)
        if t_left > t_right:
            return None
    if direction_opt:
        t = t_right if _dot(opt, direction) > 0.0 else t_left
    else:
        t = _dot(direction, (opt[0] - point[0], opt[1] - point[1]))
        t = min(max(t, t_left), t_right)
    return (point[0] + t * direction[0], point[1] + t * direction[1])


def linear_program2(lines, radius, opt, direction_opt=False):
    """Closest velocity to ``opt`` satisfying the lines in order; (index of first failure, result)."""
    if direction_opt:
        result = (opt[0] * radius, opt[1] * radius)
    elif _dot(opt, opt) > radius * radius:
        n = math.sqrt(opt[0] * opt[0] + opt[1] * opt[1])
        result = (opt[0] / n * radius, opt[1] / n * radius)
    else:
        result = (opt[0], opt[1])
    for i, (point, direction) in enumerate(lines):
        if _det(direction, (point[0] - result[0], point[1] - result[1])) > 0.0:
            new = _linear_program1(lines, i, radius, opt, direction_opt)
            if new is None:
                return i, result
            result = new
    return len(lines), result


def linear_program3(lines, num_hard, begin, radius, result):
    """Infeasible case: the velocity minimizing the largest violation of the soft lines."""
    distance = 0.0
    for i in range(begin, len(lines)):
        pi, di = lines[i]
        if _det(di, (pi[0] - result[0], pi[1] - result[1])) > distance:
            proj = list(lines[:num_hard])
            for j in range(num_hard, i):
                pj, dj = lines[j]
                determinant = _det(di, dj)
                if abs(determinant) <= EPS:
                    if _dot(di, dj) > 0.0:
                        continue
                    point = (0.5 * (pi[0] + pj[0]), 0.5 * (pi[1] + pj[1]))
                else:
                    s = _det(dj, (pi[0] - pj[0], pi[1] - pj[1])) / determinant
                    point = (pi[0] + s * di[0], pi[1] + s * di[1])
                d = (dj[0] - di[0], dj[1] - di[1])
                n = math.sqrt(d[0] * d[0] + d[1] * d[1])
                proj.append((point, (d[0] / n, d[1] / n)))
            fail, new = linear_program2(proj, radius, (-di[1], di[0]), True)
            if fail >= len(proj):
                result = new
            distance = _det(di, (pi[0] - result[0], pi[1] - result[1]))
    return result


def neighbors_of(i: int, positions: np.ndarray, neighbor_dist: float, max_neighbors: int) -> list[int]:
    """Indices of agent i's neighbours, nearest first (RVO2's agentNeighbors_ order)."""
    d2 = np.sum((positions - positions[i]) ** 2, axis=1)
    order = [j for j in np.argsort(d2, kind="stable") if j != i and d2[j] < neighbor_dist ** 2]
    return [int(j) for j in order[:max_neighbors]]


def orca_velocity(i: int, positions: np.ndarray, velocities: np.ndarray, radii: np.ndarray,
                  preferred: np.ndarray, max_speed: float, tau: float, dt: float,
                  neighbor_dist: float = np.inf, max_neighbors: int = 1 << 30,
                  hard_lines: Sequence = ()) -> tuple[np.ndarray, bool]:
    """Agent i's new velocity, and whether the ORCA half-planes were feasible."""
    f = float
    nb = neighbors_of(i, positions, neighbor_dist, max_neighbors)

    def vec(v):
        return (f(v[0]), f(v[1]))

    lines = [(vec(p), vec(d)) for p, d in hard_lines] + orca_lines(
        vec(positions[i]), vec(velocities[i]), f(radii[i]),
        [(vec(positions[j]), vec(velocities[j]), f(radii[j])) for j in nb], f(tau), f(dt))
    fail, result = linear_program2(lines, f(max_speed), vec(preferred[i]))
    feasible = fail >= len(lines)
    if not feasible:
        result = linear_program3(lines, len(hard_lines), fail, f(max_speed), result)
    return np.array(result, dtype=float), feasible
