"""Time-indexed references along a path (DESIGN.md section 5).

Step k of agent i's reference is the point v_ref * Delta * k further along its path than the
agent's current progress (the arc length of its closest point on the path); past the goal
the reference stays at the goal.
"""

from __future__ import annotations

import numpy as np


def arc_lengths(path: np.ndarray) -> np.ndarray:
    """Cumulative arc length at each vertex of a polyline (M, 2)."""
    path = np.asarray(path, dtype=float)
    d = path[1:] - path[:-1]
    out = np.zeros(len(path))
    np.add.accumulate(np.hypot(d[:, 0], d[:, 1]), out=out[1:])  # np.cumsum, without its wrapper
    return out


def path_progress(path: np.ndarray, point: np.ndarray, s: np.ndarray | None = None) -> float:
    """Arc length of the point of the polyline closest to ``point`` (``s``: its
    ``arc_lengths`` if the caller has them)."""
    path = np.asarray(path, dtype=float)
    if len(path) == 1:
        return 0.0
    a = path[:-1]
    ab = path[1:] - a
    denom = np.maximum(np.einsum("ij,ij->i", ab, ab), 1e-18)
    t = np.minimum(np.maximum(np.einsum("ij,ij->i", point - a, ab) / denom, 0.0), 1.0)
    off = a + t[:, None] * ab  # the closest point of each segment, then its offset from point
    off -= point
    seg = int(np.argmin(np.sqrt(np.einsum("ij,ij->i", off, off))))
    s = arc_lengths(path) if s is None else s
    return float(s[seg] + t[seg] * np.sqrt(denom[seg]))


def points_at_arc_length(path: np.ndarray, s_query: np.ndarray, s: np.ndarray | None = None) -> np.ndarray:
    """Points of the polyline at arc lengths ``s_query`` (clamped to [0, length]); ``s``: its
    ``arc_lengths`` if the caller has them."""
    path = np.asarray(path, dtype=float)
    s = arc_lengths(path) if s is None else s
    s_query = np.minimum(np.maximum(np.asarray(s_query, dtype=float), 0.0), s[-1])
    out = np.empty(s_query.shape + (2,))
    out[..., 0] = np.interp(s_query, s, path[:, 0])
    out[..., 1] = np.interp(s_query, s, path[:, 1])
    return out


def time_indexed_reference(path: np.ndarray, position: np.ndarray, v_ref: float,
                           dt: float, horizon: int) -> np.ndarray:
    """References tau_0..tau_T (T+1, 2) from the agent's progress along ``path``."""
    path = np.asarray(path, dtype=float)
    s = arc_lengths(path)
    s0 = path_progress(path, np.asarray(position, dtype=float)[:2], s)
    return points_at_arc_length(path, s0 + v_ref * dt * np.arange(horizon + 1), s)
