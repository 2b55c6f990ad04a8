"""The homotopy planner (paper Algorithm 1): per agent, one path per H-signature class.

For agent i, the other agents are static disks of radius r: at their current positions (the
paper), or where i will meet them (``planner.others: predicted``; ``plan_all``'s ``seen``).

* Step 4: nodes V^i = {start, goal}.
* Step 5: for every other agent j, candidate nodes Q_{ij,L/R} = p_j +/- delta d_ij^perp, with
  d_ij the unit vector from p_i to p_j; and, our addition, the same two nodes seen from the
  goal (perpendicular to the direction from g_i to p_j). With the start-side nodes alone a
  detour around the far side of j often cannot turn back to the goal without cutting j's
  disk, and whole classes go missing.
* Step 6: a node inside another agent k's disk is replaced by the midpoint of p_j and p_k
  (Q_{ij,alt}) when that midpoint clears every disk (the gap between j and k is at least 2r);
  otherwise j and k form a composite obstacle and no edge may pass between them.
* Steps 7-8: an edge joins two nodes when the segment clears every disk by r (and crosses no
  composite pair).
* Local classes (ours): the H-signature of agent i is taken w.r.t. its ``neighbourhood``
  only (``planner.neighbours``, ``planner.neighbour_radius``); the graph's nodes and the
  clearance still use every other agent. The search's states are then at most
  V 3^neighbours, and only those reached are stored.
* Steps 9-12: bounded enumeration of start -> goal paths, grouped by H-signature, shortest per
  class; a class whose shortest path loops fully around an obstacle (swept angle >= 2 pi) is
  dropped, so per obstacle there are the straight class and the other side; so is a class
  whose graph path is longer than ``max_length_ratio`` times the shortest one (before
  smoothing, which is the costly step). Done as one shortest-path search
  over (node, partial class) states, so every class reachable within ``max_path_edges``
  edges gets its shortest path without listing all paths:
  the class of a partial path start -> ... -> v is its winding relative to the segment
  start -> v, and an edge u -> v adds the winding of the triangle (start, u, v).
* Steps 5-8 and the search's rounds are compiled with numba (``_graph_kernel``,
  ``_class_rounds``): a graph has tens of nodes and a search a few hundred transitions, so
  numpy's cost per call was most of their time. The arithmetic is numpy's, operation for
  operation, so the graphs and paths are the same bit for bit.
* Steps 13-15: B-spline smoothing (scipy ``splprep``, degree D_sp, smoothing S_sp) and
  discretization along arc length at v_ref * dt. A smoothed path that would enter a disk,
  change class or turn so tightly that its points bunch up is smoothed more or less, and in
  the end replaced by the polyline itself (points exactly v_ref * dt apart).
* Step 18: the joint set is the Cartesian product of the per-agent sets; it is never built
  here (see ``prefilter``).

A disk closer than 2r to agent i's own start or goal shrinks to half that distance, so an
agent next to another (mid-crossing, or beside one parked at its goal) can still leave
sideways; the game's constraints, not the planner, keep the real separation.
"""

from __future__ import annotations

import dataclasses as dc
import math
from typing import Sequence

import numba
import numpy as np
from scipy.interpolate import splev, splprep

from ..config import PlannerConfig
from ..references import arc_lengths, points_at_arc_length

from .signatures import NAMES, segment_angles, straight_reference, swept_angles, winding_codes

NEAR_SHRINK = 0.5  # a disk's radius is at most this fraction of its distance to start or goal
# the smoothing S_sp tried, times spline_smoothing, in order: after a tight turn / a cut corner
SMOOTHER_FIRST = (1.0, 2.0, 4.0, 0.5, 0.25)
LESS_SMOOTH_FIRST = (1.0, 0.5, 0.25, 2.0, 4.0)


@dc.dataclass(frozen=True, eq=False)
class HomotopyPath:
    """One class-representative path of agent ``agent``: discretized points (read-only), the
    graph polyline it came from, and its H-signature codes w.r.t. ``others`` (agent indices
    of its neighbourhood, in index order; an agent outside it has no entry)."""

    def __deepcopy__(self, memo):  # immutable: Drake's Value clones share it
        return self

    agent: int
    others: tuple
    codes: tuple
    points: np.ndarray
    polyline: np.ndarray
    length: float
    clear: bool = True      # False only for the straight-line fallback when no class was found

    def signature(self, names: Sequence[str]) -> dict:
        """{other agent's name: "CW" | "CCW" | "S"}."""
        return {names[j]: NAMES[c] for j, c in zip(self.others, self.codes)}


def _readonly(a: np.ndarray) -> np.ndarray:
    a = np.array(a, dtype=float)
    a.setflags(write=False)
    return a


def _compiled(fn):
    """``numba.njit``, cached on disk (the package's ``__pycache__``, else numba's user-wide
    cache directory); compiled anew in each process where neither is writable."""
    try:
        return numba.njit(cache=True)(fn)
    except RuntimeError:  # numba: "cannot cache function ...: no locator available"
        return numba.njit(fn)


@_compiled
def _segment_distance(ax: float, ay: float, bx: float, by: float, px: float, py: float) -> float:
    """Distance from the segment a -> b to the point p (step 8's edge test, ``neighbourhood``)."""
    abx, aby = bx - ax, by - ay
    denom = max(abx * abx + aby * aby, 1e-300)
    acx, acy = ax - px, ay - py
    t = min(max(-(acx * abx + acy * aby) / denom, 0.0), 1.0)
    acx, acy = acx + t * abx, acy + t * aby
    return np.sqrt(acx * acx + acy * acy)


@_compiled
def _segment_distances(ax: float, ay: float, bx: float, by: float, points: np.ndarray) -> np.ndarray:
    """``_segment_distance`` from the segment a -> b to each of ``points`` (n, 2)."""
    out = np.empty(len(points))
    for k in range(len(points)):
        out[k] = _segment_distance(ax, ay, bx, by, points[k, 0], points[k, 1])
    return out


@dc.dataclass(frozen=True)
class AgentGraph:
    """G^i = (V^i, E^i) of Algorithm 1, with what was decided while building it."""

    nodes: np.ndarray       # (V, 2): start, goal, then the sampled nodes (Q, G, alt per other agent)
    edges: np.ndarray       # (V, V) bool
    radii: np.ndarray       # (n_others,) disk radius per other agent (after shrinking)
    composite: tuple        # pairs (j, k) of agent indices forming composite obstacles


@_compiled
def _clear_of(qx: float, qy: float, centers: np.ndarray, reach2: np.ndarray) -> bool:
    """Whether the point (qx, qy) is outside every disk (squared radii ``reach2``)."""
    for k in range(len(centers)):
        dx, dy = centers[k, 0] - qx, centers[k, 1] - qy
        if not dx * dx + dy * dy >= reach2[k]:
            return False
    return True


@_compiled
def _graph_kernel(sx: float, sy: float, gx: float, gy: float, centers: np.ndarray,
                  radii: np.ndarray, node_offset: float):
    """Steps 5-8 of ``build_agent_graph`` (compiled, see the module docstring): (nodes (V, 2),
    edges (V, V), composite pairs (P, 2) of center indices)."""
    n = len(centers)
    reach2 = np.empty(n)
    for k in range(n):
        reach2[k] = (radii[k] - 1e-12) * (radii[k] - 1e-12)
    nodes = np.empty((2 + 4 * n, 2))
    nodes[0, 0], nodes[0, 1], nodes[1, 0], nodes[1, 1] = sx, sy, gx, gy
    V = 2
    composite = np.empty((4 * n, 2), np.int64)
    P = 0
    for j in range(n):
        cx, cy = centers[j, 0], centers[j, 1]
        for side in range(2):  # Q_{ij}: seen from the start; G_{ij}: from the goal
            dx, dy = (cx - sx, cy - sy) if side == 0 else (cx - gx, cy - gy)
            norm = max(np.sqrt(dx * dx + dy * dy), 1e-12)
            dx, dy = dx / norm, dy / norm
            for offset in (node_offset, -node_offset):  # L, R: along d_ij^perp = (-dy, dx)
                qx, qy = cx + offset * -dy, cy + offset * dx
                if _clear_of(qx, qy, centers, reach2):
                    nodes[V, 0], nodes[V, 1] = qx, qy
                    V += 1
                    continue
                # blocked: the nearest agent k != j whose disk holds q (ties: the first)
                k_of, nearest = -1, np.inf
                for k in range(n):
                    if k != j:
                        ex, ey = centers[k, 0] - qx, centers[k, 1] - qy
                        d = np.sqrt(ex * ex + ey * ey)
                        if d < radii[k] - 1e-12 and d < nearest:
                            k_of, nearest = k, d
                if k_of < 0:
                    continue
                ax, ay = 0.5 * (cx + centers[k_of, 0]), 0.5 * (cy + centers[k_of, 1])
                if _clear_of(ax, ay, centers, reach2):  # Q_{ij,alt}
                    nodes[V, 0], nodes[V, 1] = ax, ay
                    V += 1
                else:
                    composite[P, 0], composite[P, 1] = min(j, k_of), max(j, k_of)
                    P += 1
    # Duplicate alt nodes (from j's and k's side) add nothing: keep each first occurrence
    # (and the start and the goal, however close), equal to 9 decimals.
    rounded = np.rint(nodes[:V] * 1e9) / 1e9
    keep = np.empty(V, np.int64)
    K = 0
    for a in range(V):
        fresh = True
        if a >= 2:
            for b in range(K):
                if rounded[keep[b], 0] == rounded[a, 0] and rounded[keep[b], 1] == rounded[a, 1]:
                    fresh = False
                    break
        if fresh:
            keep[K] = a
            K += 1
    nodes = nodes[keep[:K]]
    # An edge clears every disk by its radius and crosses no composite pair (symmetric).
    edges = np.zeros((K, K), np.bool_)
    for u in range(K):
        ax, ay = nodes[u, 0], nodes[u, 1]
        for v in range(u + 1, K):
            bx, by = nodes[v, 0], nodes[v, 1]
            abx, aby = bx - ax, by - ay
            ok = True
            for k in range(n):
                if not _segment_distance(ax, ay, bx, by, centers[k, 0], centers[k, 1]) >= radii[k] - 1e-9:
                    ok = False
                    break
            for p in range(P):
                if not ok:
                    break
                c0x, c0y = centers[composite[p, 0], 0], centers[composite[p, 0], 1]
                c1x, c1y = centers[composite[p, 1], 0], centers[composite[p, 1], 1]
                o1 = abx * (c0y - ay) - aby * (c0x - ax)
                o2 = abx * (c1y - ay) - aby * (c1x - ax)
                o3 = (c1x - c0x) * (ay - c0y) - (c1y - c0y) * (ax - c0x)
                o4 = (c1x - c0x) * (by - c0y) - (c1y - c0y) * (bx - c0x)
                ok = not (o1 * o2 < 0 and o3 * o4 < 0)
            edges[u, v] = edges[v, u] = ok
    edges[:, 0] = False   # never return to the start
    edges[1, :] = False   # paths end at the goal
    return nodes, edges, composite[:P]


def build_agent_graph(i: int, positions: np.ndarray, goal: np.ndarray,
                      params: PlannerConfig) -> AgentGraph:
    """Algorithm 1, steps 4-8, for agent ``i`` among ``positions`` (N, 2)."""
    positions, goal = np.asarray(positions, float), np.asarray(goal, float)
    N = len(positions)
    others = [j for j in range(N) if j != i]
    p_i = positions[i]
    centers = positions[others]
    r = params.clearance
    to_start, to_goal = centers - p_i, centers - goal
    radii = np.minimum(r, NEAR_SHRINK * np.minimum(
        np.sqrt(to_start[:, 0] * to_start[:, 0] + to_start[:, 1] * to_start[:, 1]),
        np.sqrt(to_goal[:, 0] * to_goal[:, 0] + to_goal[:, 1] * to_goal[:, 1])))
    nodes, edges, pairs = _graph_kernel(float(p_i[0]), float(p_i[1]), float(goal[0]), float(goal[1]),
                                        np.ascontiguousarray(centers), radii, float(params.node_offset))
    composite = {(others[j], others[k]) for j, k in pairs.tolist()}
    return AgentGraph(nodes, edges, radii, tuple(sorted(composite)))


def neighbourhood(i: int, positions: np.ndarray, goal: np.ndarray, params: PlannerConfig) -> tuple:
    """Agent i's neighbourhood: the other agents its H-signature has entries for (local
    classes, ``PlannerConfig``), in index order. Nearest to i's straight line start -> goal
    first (ties: lower index), at most ``neighbours``, within ``neighbour_radius`` if set;
    every other agent when they are few enough and there is no radius."""
    others = [j for j in range(len(positions)) if j != i]
    radius = params.neighbour_radius
    if len(others) <= params.neighbours and radius <= 0:
        return tuple(others)
    positions, goal = np.asarray(positions, float), np.asarray(goal, float)
    d = _segment_distances(positions[i, 0], positions[i, 1], goal[0], goal[1],
                           np.ascontiguousarray(positions[others]))
    order = [n for n in np.argsort(d, kind="stable") if radius <= 0 or d[n] <= radius]
    return tuple(sorted(others[n] for n in order[:params.neighbours]))


@_compiled
def _class_rounds(edges: np.ndarray, tri: np.ndarray, seg_len: np.ndarray, max_edges: int):
    """The rounds of ``_class_search`` (compiled: a few hundred transitions a graph). Returns
    (goal classes, sorted; their paths, concatenated; each path's end; expanded, transitions,
    states). A state's key is v 3^m + c; the stored states are those reached."""
    V, m = tri.shape[0], tri.shape[2]
    C = 3 ** m
    powers = np.empty(m, np.int64)
    for k in range(m):
        powers[k] = 3 ** k
    step_c = np.zeros((V, V), np.int64)  # an edge's change of the class index
    for u in range(V):
        for v in range(V):
            for k in range(m):
                step_c[u, v] += tri[u, v, k] * powers[k]
    zero = (C - 1) // 2  # all digits 0 -> (0+1) * 3^k summed
    slot = {zero: 0}  # reached state key -> its index in dist, pred_u, pred_c
    dist, pred_u, pred_c = [0.0], [-1], [-1]
    us, cs, ds = [0], [zero], [0.0]  # the frontier, in key order
    expanded = transitions = 0
    for _ in range(max_edges):
        if len(us) == 0:
            break
        expanded += len(us)
        # Transitions (frontier state, v) along its out-edges, state by state; per target
        # state the cheapest (ties: the first).
        best = {-1: -1}
        t_cand, t_src, t_v, t_c = [0.0], [0], [0], [0]
        for f in range(len(us)):
            u, c = us[f], cs[f]
            for v in range(V):
                if not edges[u, v]:
                    continue
                within = True
                for k in range(m):
                    digit = (c // powers[k]) % 3 - 1 + tri[u, v, k]
                    if digit > 1 or digit < -1:
                        within = False
                        break
                if not within:
                    continue
                key = v * C + c + step_c[u, v]
                cand = ds[f] + seg_len[u, v]
                n = len(t_cand)
                if key not in best or cand < t_cand[best[key]]:
                    best[key] = n
                t_cand.append(cand)
                t_src.append(f)
                t_v.append(v)
                t_c.append(c + step_c[u, v])
        transitions += len(t_cand) - 1
        if len(t_cand) == 1:
            break
        best.pop(-1)
        keys = np.array(list(best.keys()))
        keys.sort()
        next_us, next_cs, next_ds = [0], [0], [0.0]
        for key in keys:
            n = best[key]
            tl, f = t_cand[n], t_src[n]
            s = slot.get(key, -1)
            if s >= 0 and not tl < dist[s] - 1e-12:
                continue
            if s < 0:
                s = len(dist)
                slot[key] = s
                dist.append(tl)
                pred_u.append(us[f])
                pred_c.append(cs[f])
            else:
                dist[s], pred_u[s], pred_c[s] = tl, us[f], cs[f]
            if t_v[n] != 1:  # the goal is not expanded further
                next_us.append(t_v[n])
                next_cs.append(t_c[n])
                next_ds.append(tl)
        us, cs, ds = next_us[1:], next_cs[1:], next_ds[1:]
    goal = []
    for key in slot:
        if C <= key < 2 * C:
            goal.append(key - C)
    classes = np.array(goal, np.int64)
    classes.sort()
    paths, ends = [0], [0]
    for c in classes:
        path = [1]
        v, cc = 1, c
        while v != 0:
            s = slot[v * C + cc]
            v, cc = pred_u[s], pred_c[s]
            path.append(v)
        paths.extend(path[::-1])
        ends.append(len(paths) - 1)
    return (classes, np.array(paths[1:], np.int64), np.array(ends[1:], np.int64),
            expanded, transitions, len(slot))


def _class_search(graph: AgentGraph, centers: np.ndarray, max_edges: int, work: dict | None = None):
    """Shortest path start -> goal per reachable class; returns {codes: node list}, in class order.

    States are (node v, partial class c: base-3 digits, one per center); only those reached
    are stored, so memory and work follow the states reached, not the 3^m classes. Rounds of
    relaxation along one more edge, at most ``max_edges``; per state the cheapest transition
    (ties: the first, frontier states in key order v 3^m + c). ``work`` (optional)
    accumulates ``expanded`` (states expanded), ``transitions`` (edges tried) and ``states``
    (reached).
    """
    nodes, edges = graph.nodes, graph.edges
    V, m = len(nodes), len(centers)
    if m == 0 and edges[0, 1]:
        return {(): [0, 1]}
    # (m == 0 and no direct edge: the disks of agents outside the neighbourhood block it; the
    # search below finds the one class's shortest path round them)
    # an edge u -> v's triangle (start, u, v), on the edges only (the rest is never read)
    eu, ev = np.nonzero(edges)
    A0 = segment_angles(nodes[0], nodes, centers)                                # (V, m)
    tri = np.zeros((V, V, m), np.int64)
    tri[eu, ev] = np.rint((A0[eu] + segment_angles(nodes[eu], nodes[ev], centers) - A0[ev])
                          / (2 * np.pi))
    delta = nodes[:, None, :] - nodes[None, :, :]
    seg_len = np.sqrt(delta[..., 0] * delta[..., 0] + delta[..., 1] * delta[..., 1])
    if V * 3 ** m >= 2 ** 63:  # the state keys v 3^m + c are int64
        raise ValueError(f"planner.neighbours: {m} neighbours with {V} nodes are too many for the class search")
    classes, flat, ends, expanded, transitions, states = _class_rounds(edges, tri, seg_len, int(max_edges))
    if work is not None:
        for name, value in (("expanded", expanded), ("transitions", transitions), ("states", states)):
            work[name] = work.get(name, 0) + int(value)
    codes = (classes[:, None] // 3 ** np.arange(m, dtype=np.int64)) % 3 - 1
    paths = np.split(flat, ends[:-1])
    return {tuple(code): path.tolist() for code, path in zip(codes.tolist(), paths)}


def _grid(stop: float, num: int) -> np.ndarray:
    """``np.linspace(0.0, stop, num)``, the same floats (numpy 2's linspace: arange times
    stop / (num - 1), the last set to stop; a test checks it), without its generic set-up
    (two per smoothed path)."""
    if not (stop > 0.0 and num >= 2):
        return np.linspace(0.0, stop, num)
    y = np.arange(num, dtype=float)
    y *= stop / (num - 1)
    y[-1] = stop
    return y


def _discretize(curve: np.ndarray, step: float) -> np.ndarray:
    """Points every ``step`` of arc length along a dense curve, ending exactly at its end."""
    s = arc_lengths(curve)
    samples = np.arange(0.0, s[-1], step)
    if s[-1] - samples[-1] > 1e-9:
        samples = np.concatenate((samples, s[-1:]))  # np.interp gives the end point itself
    return points_at_arc_length(curve, samples, s)


def _spline_fits(polyline: np.ndarray, params: PlannerConfig, step: float):
    """``fit(sigma)``: a B-spline fit of the polyline (RMS deviation ~ sigma), discretized;
    None if degenerate. The dense samples the fits share are computed once."""
    s = arc_lengths(polyline)
    length = s[-1]
    dense = points_at_arc_length(polyline, _grid(length, max(8, int(length / 0.25) + 1)), s)
    w = np.ones(len(dense))
    w[0] = w[-1] = 1e3
    u = _grid(1.0, int(2 * length / step) + 2)

    def fit(sigma):
        try:
            tck, _ = splprep(dense.T, w=w, k=min(params.spline_degree, len(dense) - 1),
                             s=len(dense) * sigma ** 2, quiet=2)
        except Exception:
            return None
        knots, coefficients, degree = tck
        curve = np.empty((len(u), 2))  # splev per coordinate: what it does for a parametric tck
        for d in range(2):
            curve[:, d] = splev(u, (knots, coefficients[d], degree))
        curve[0], curve[-1] = polyline[0], polyline[-1]
        return _discretize(curve, step)
    return fit


def _discretize_by_chord(polyline: np.ndarray, step: float) -> np.ndarray:
    """Points on the polyline exactly ``step`` apart (straight-line distance), ending at its end.

    Used for the unsmoothed fallback: arc-length sampling would put two points across a corner
    closer than ``step``. Plain floats: this loop runs once per output point.
    """
    verts = [(float(x), float(y)) for x, y in polyline]
    cx, cy = verts[0]
    out = [(cx, cy)]
    m = 0  # current segment verts[m] -> verts[m + 1]
    step2 = step * step
    while True:
        while m < len(verts) - 1 and (verts[m + 1][0] - cx) ** 2 + (verts[m + 1][1] - cy) ** 2 < step2:
            m += 1
        if m >= len(verts) - 1:
            break
        (ax, ay), (bx, by) = verts[m], verts[m + 1]
        dx, dy, fx, fy = bx - ax, by - ay, ax - cx, ay - cy
        # |a + t d - c| = step: the root t in [0, 1] furthest along.
        qa, qb, qc = dx * dx + dy * dy, 2 * (fx * dx + fy * dy), fx * fx + fy * fy - step2
        t = (-qb + math.sqrt(max(qb * qb - 4 * qa * qc, 0.0))) / (2 * qa)
        cx, cy = ax + t * dx, ay + t * dy
        out.append((cx, cy))
    if math.hypot(out[-1][0] - verts[-1][0], out[-1][1] - verts[-1][1]) > 1e-9:
        out.append(verts[-1])
    return np.array(out)


def _spacing_ok(pts: np.ndarray, step: float, rtol: float = 0.01) -> bool:
    d = pts[1:-1] - pts[:-2]
    chords = np.sqrt(d[:, 0] * d[:, 0] + d[:, 1] * d[:, 1])
    return bool(np.all(np.abs(chords - step) <= rtol * step))


def smooth_and_discretize(polyline: np.ndarray, codes: np.ndarray, centers: np.ndarray,
                          radii: np.ndarray, params: PlannerConfig, step: float,
                          class_centers: np.ndarray | None = None,
                          reference: tuple | None = None) -> np.ndarray:
    """Algorithm 1 steps 13-14: smooth, then discretize at v_ref * dt.

    ``codes`` are the class w.r.t. ``class_centers`` (the neighbourhood; default every disk;
    ``reference``: their ``straight_reference`` for the polyline's ends, if the caller has it).
    A smoothed path is kept only if it clears every disk, keeps the class, and has no turn so
    tight that consecutive points come closer than ``step`` by more than 1 %; otherwise the
    spline is tried smoother (tight turns) and less smooth (cut corners), and in the end the
    polyline itself is discretized. Smoother fits first when S_sp's fit turns too tightly, less
    smooth ones first when it cuts into a disk or changes class (a smoother fit mostly cuts
    the corners more); the first fit that passes is kept.
    """
    sigma = params.spline_smoothing
    if len(polyline) > 2 and sigma > 0.0:
        fit = _spline_fits(polyline, params, step)
        classed = centers if class_centers is None else class_centers
        end = polyline[-1].tolist()  # a fit starts at polyline[0] and ends at `end` or a sample
        if reference is None and len(centers):
            reference = straight_reference(polyline[0], polyline[-1], classed)
        order = SMOOTHER_FIRST
        for n in range(len(order)):
            pts = fit(sigma * order[n])
            if pts is None:
                break
            if not _spacing_ok(pts, step):  # the cheapest test first (all three must pass)
                continue
            if len(centers):
                gx, gy = pts[:, 0, None] - centers[:, 0], pts[:, 1, None] - centers[:, 1]
                d = np.sqrt(gx * gx + gy * gy)
                ends_as_polyline = pts[-1].tolist() == end
                if not (np.all(d >= radii - 1e-9) and np.array_equal(
                        winding_codes(pts, classed, reference=reference if ends_as_polyline else None), codes)):
                    if n == 0:
                        order = LESS_SMOOTH_FIRST
                    continue
            return pts
    if len(polyline) == 2:
        return _discretize(polyline, step)  # a straight line: arc length is chord length
    return _discretize_by_chord(polyline, step)


def plan_agent(i: int, positions: np.ndarray, goal: np.ndarray, params: PlannerConfig,
               step: float, work: dict | None = None) -> list[HomotopyPath]:
    """Pi_valid^i: agent i's class-representative paths, shortest first (points ``step`` apart).
    Classes are w.r.t. agent i's ``neighbourhood``; every other agent is a disk the paths
    clear. ``work``: see ``_class_search``."""
    positions = np.asarray(positions, dtype=float)
    goal = np.asarray(goal, dtype=float)
    others = tuple(j for j in range(len(positions)) if j != i)
    local = neighbourhood(i, positions, goal, params)
    if np.hypot(*(goal - positions[i])) < 1e-9:  # at its goal (a standing player): one class, staying
        point = _readonly(goal[None])
        return [HomotopyPath(i, local, (0,) * len(local), point, _readonly(np.vstack([goal, goal])), 0.0)]
    graph = build_agent_graph(i, positions, goal, params)
    centers = positions[list(others)]
    class_centers = positions[list(local)]
    classes = {}
    reference = straight_reference(positions[i], goal, class_centers)  # every path's ends
    for _, node_ids in _class_search(graph, class_centers, params.max_path_edges, work).items():
        polyline = graph.nodes[node_ids]
        swept = swept_angles(polyline, class_centers)
        if np.any(np.abs(swept) >= 2 * np.pi - 1e-9):
            continue  # a full loop around an obstacle: never a sensible strategy
        codes = winding_codes(polyline, class_centers, swept, reference) if len(local) else np.zeros(0, int)
        key = tuple(int(c) for c in codes)
        if key not in classes:  # two search classes can meet under the on-segment rule
            classes[key] = (polyline, codes, float(arc_lengths(polyline)[-1]))
    paths = []
    if classes:
        limit = params.max_length_ratio * min(length for _, _, length in classes.values())
        for key, (polyline, codes, length) in classes.items():
            if length > limit + 1e-9:
                continue  # a detour: dropped before the (costly) smoothing
            pts = smooth_and_discretize(polyline, codes, centers, graph.radii, params, step, class_centers,
                                        reference)
            seg = float(arc_lengths(pts)[-1])
            paths.append(HomotopyPath(i, local, key, _readonly(pts), _readonly(polyline), seg))
    else:
        # Boxed in (composite obstacles all round): the straight line keeps the agent a player;
        # the game's constraints, not this path, decide what it can do.
        polyline = np.array([positions[i], goal])
        codes = winding_codes(polyline, class_centers, reference=reference) if len(local) else np.zeros(0, int)
        pts = _discretize(polyline, step)
        paths.append(HomotopyPath(i, local, tuple(int(c) for c in codes), _readonly(pts),
                                  _readonly(polyline), float(np.linalg.norm(goal - positions[i])),
                                  clear=False))
    paths.sort(key=lambda p: p.length)
    return paths


def plan_all(positions: np.ndarray, goals: np.ndarray, params: PlannerConfig,
             step: float, pool=None, seen: np.ndarray | None = None,
             agents=None) -> list[list[HomotopyPath]]:
    """Pi_valid^i for every agent of ``agents`` (default all; Algorithm 1); the joint set is
    their Cartesian product. ``seen`` (N, N, 2): where agent i places every other agent (row
    i; ``planner.others``), default where they are now (the paper's snapshot). The agents are
    independent: ``pool`` (``game.parallel.CandidateSolver``) spreads them over its worker
    processes."""
    agents = range(len(positions)) if agents is None else agents
    args = [(int(i), positions if seen is None else seen[i], goals[i], params, step) for i in agents]
    if pool is not None and pool.live_workers:
        return pool.map(plan_agent, args)
    return [plan_agent(*a) for a in args]


def warm_up() -> None:
    """Compile the planner's numba kernels now (or load them from numba's cache, about 0.3 s
    in a fresh process; compiling them takes seconds, once per install), not in a tick."""
    plan_agent(0, np.array([[-4.0, 0.0], [-1.5, 0.0], [1.5, 0.0]]), np.array([4.0, 0.0]), PlannerConfig(), 0.1)
