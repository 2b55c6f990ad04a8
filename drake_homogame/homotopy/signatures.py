"""H-signatures (paper Definition 1), keyed by the other agent's identity.

Our definition (DESIGN.md section 5): for a path from s to g and an obstacle point c, close
the path with the straight segment g -> s and take the winding number of that loop around c:

* +1 -> ``CCW``: the path goes counter-clockwise around c, i.e. keeps the obstacle on its left;
* -1 -> ``CW``: clockwise, keeps the obstacle on its right;
*  0 -> ``S``: homotopic to the straight segment s -> g with respect to c.

The winding number is (swept angle of the path - swept angle of the segment s -> g) / 2 pi;
each segment's swept angle is atan2(cross, dot) of its end vectors as seen from c, which is
exact for any segment that does not touch c, however coarse the path.

When c lies on the segment s -> g itself (within ``ON_SEGMENT_TOL``) the straight segment is
no path at all and there is no ``S``: the entry is the side on which the path passes.
"""

from __future__ import annotations

import numpy as np

CW, S, CCW = -1, 0, 1
ABSENT = 2  # in a joint class array: the other agent is outside this agent's neighbourhood (local classes)
NAMES = {CW: "CW", S: "S", CCW: "CCW"}
CODES = {v: k for k, v in NAMES.items()}
ON_SEGMENT_TOL = 1e-9


def _offset_angles(ax, ay, bx, by) -> np.ndarray:
    """Signed angle from offset (ax, ay) to offset (bx, by), both taken from one center."""
    return np.arctan2(ax * by - ay * bx, ax * bx + ay * by)


def segment_angles(a: np.ndarray, b: np.ndarray, centers: np.ndarray) -> np.ndarray:
    """Signed angle swept by segments a -> b as seen from each center: (..., n_centers).

    ``a`` and ``b`` are (..., 2); ``centers`` is (n_centers, 2). Per coordinate: contiguous
    arrays (the class search's V x V x m and every smoothed path's check).
    """
    cx, cy = centers[:, 0], centers[:, 1]
    return _offset_angles(a[..., 0, None] - cx, a[..., 1, None] - cy, b[..., 0, None] - cx, b[..., 1, None] - cy)


def swept_angles(path: np.ndarray, centers: np.ndarray) -> np.ndarray:
    """Total signed angle swept by a polyline (M, 2) around each center (n_centers,): the
    ``segment_angles`` of its segments, each vertex's offset from the centers taken once."""
    x, y = path[:, 0, None] - centers[:, 0], path[:, 1, None] - centers[:, 1]
    return _offset_angles(x[:-1], y[:-1], x[1:], y[1:]).sum(axis=0)


def on_segment(s: np.ndarray, g: np.ndarray, centers: np.ndarray, tol: float = ON_SEGMENT_TOL) -> np.ndarray:
    """Whether each center lies on the segment s -> g."""
    d = g - s
    length2 = max(float(d @ d), 1e-300)
    t = np.minimum(np.maximum((centers - s) @ d / length2, 0.0), 1.0)
    gap = s + t[:, None] * d - centers
    return np.sqrt(gap[:, 0] * gap[:, 0] + gap[:, 1] * gap[:, 1]) <= tol


def straight_reference(s: np.ndarray, g: np.ndarray, centers: np.ndarray) -> tuple:
    """What ``winding_codes`` compares a path s -> g with: the swept angles of the straight
    segment s -> g, and which centers lie on it (the same for every path of one agent)."""
    return segment_angles(s, g, centers), on_segment(s, g, centers)


def winding_codes(path: np.ndarray, centers: np.ndarray, swept: np.ndarray | None = None,
                  reference: tuple | None = None) -> np.ndarray:
    """H-signature entries (CW = -1, S = 0, CCW = +1) of a polyline w.r.t. each center
    (``swept``: its ``swept_angles``, ``reference``: the ``straight_reference`` of its two
    ends, if the caller has them)."""
    path = np.asarray(path, dtype=float)
    centers = np.asarray(centers, dtype=float).reshape(-1, 2)
    swept = swept_angles(path, centers) if swept is None else swept
    straight, degenerate = straight_reference(path[0], path[-1], centers) if reference is None else reference
    codes = np.rint((swept - straight) / (2.0 * np.pi)).astype(int)
    return codes_with_on_segment_rule(codes, swept, degenerate)


def codes_with_on_segment_rule(codes: np.ndarray, swept: np.ndarray, degenerate: np.ndarray) -> np.ndarray:
    """Clip to {-1, 0, 1}; for centers on the straight segment, the side the path passes on."""
    codes = np.minimum(np.maximum(codes, -1), 1)
    return np.where(degenerate, np.where(swept > 0, CCW, CW), codes) if np.any(degenerate) else codes


def h_signature(path: np.ndarray, others: dict) -> dict:
    """H-signature of ``path`` w.r.t. the named obstacle points: {name: "CW" | "CCW" | "S"}."""
    names = list(others)
    if not names:
        return {}
    codes = winding_codes(path, np.array([others[n] for n in names], dtype=float))
    return {n: NAMES[int(c)] for n, c in zip(names, codes)}
