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
import functools
import math
from typing import Sequence

import numpy as np
from scipy.interpolate import splev, splprep

from ..config import PlannerConfig
from ..references import arc_lengths, points_at_arc_length


from .signatures import NAMES, segment_angles, straight_reference, swept_angles, winding_codes

DENSE_STATES = 1 << 16  # the class search indexes its states directly up to this many (node, class) pairs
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


def _segment_point_distance(a: np.ndarray, b: np.ndarray, c: np.ndarray) -> np.ndarray:
    """Distance from each segment (..., 2) a -> b (same shapes) to each point c (n, 2): (..., n).
    Per coordinate (contiguous arrays: the pairs x n edge test of step 8 is most of a graph)."""
    ax, ay = a[..., 0, None], a[..., 1, None]
    abx = (b[..., 0] - a[..., 0])[..., None]
    aby = (b[..., 1] - a[..., 1])[..., None]
    acx, acy = ax - c[:, 0], ay - c[:, 1]
    denom = np.maximum(abx * abx + aby * aby, 1e-300)
    t = acx * abx
    t += acy * aby
    t = np.minimum(np.maximum(-t / denom, 0.0), 1.0)
    acx += t * abx
    acy += t * aby
    acx *= acx
    acy *= acy
    acx += acy
    return np.sqrt(acx, out=acx)


@functools.lru_cache(maxsize=64)
def _node_pairs(n: int) -> tuple:
    """``np.triu_indices(n, 1)``, read-only, once per graph size (a graph's edge test)."""
    u, v = np.triu_indices(n, 1)
    u.setflags(write=False)
    v.setflags(write=False)
    return u, v


def _segments_cross(a, b, c, d) -> np.ndarray:
    """Whether segments a -> b (..., 2) properly cross segment c -> d (2,), or, with c and d
    (n, 2), each of n segments: (..., n)."""
    if np.ndim(c) == 2:
        a, b = a[..., None, :], b[..., None, :]

    def orient(p, q, r):
        return (q[..., 0] - p[..., 0]) * (r[..., 1] - p[..., 1]) - (q[..., 1] - p[..., 1]) * (r[..., 0] - p[..., 0])
    o1, o2 = orient(a, b, c), orient(a, b, d)
    o3, o4 = orient(c, d, a), orient(c, d, b)
    return (o1 * o2 < 0) & (o3 * o4 < 0)


@dc.dataclass(frozen=True)
class AgentGraph:
    """G^i = (V^i, E^i) of Algorithm 1, with what was decided while building it."""

    nodes: np.ndarray       # (V, 2): start, goal, then the sampled nodes
    labels: tuple           # per node: "start", "goal", "Q_{j}L", "Q_{j}R", "alt_{j}_{k}"
    edges: np.ndarray       # (V, V) bool
    radii: np.ndarray       # (n_others,) disk radius per other agent (after shrinking)
    composite: tuple        # pairs (j, k) of agent indices forming composite obstacles


def build_agent_graph(i: int, positions: np.ndarray, goal: np.ndarray,
                      params: PlannerConfig) -> AgentGraph:
    """Algorithm 1, steps 4-8, for agent ``i`` among ``positions`` (N, 2)."""
    N = len(positions)
    others = [j for j in range(N) if j != i]
    p_i = positions[i]
    centers = positions[others]
    r = params.clearance
    to_start, to_goal = centers - p_i, centers - goal
    radii = np.minimum(r, NEAR_SHRINK * np.minimum(
        np.sqrt(to_start[:, 0] * to_start[:, 0] + to_start[:, 1] * to_start[:, 1]),
        np.sqrt(to_goal[:, 0] * to_goal[:, 0] + to_goal[:, 1] * to_goal[:, 1])))

    cx, cy, reach2 = centers[:, 0], centers[:, 1], (radii - 1e-12) ** 2

    def clear(q):
        """Whether each point q (..., 2) is outside every disk."""
        dx, dy = cx - q[..., 0, None], cy - q[..., 1, None]
        return np.all(dx * dx + dy * dy >= reach2, axis=-1)

    # Q_{ij,L/R}: perpendicular to d_ij, the direction from p_i to p_j (the paper's nodes);
    # G_{ij,L/R}: the same seen from agent i's goal, so that a detour can turn back to it.
    # All 4 (N - 1) candidates at once, in the order j, (Q, G), (L, R).
    pj = np.repeat(centers, 2, axis=0)
    d = np.empty_like(pj)                                                # (2(N-1), 2)
    d[0::2], d[1::2] = to_start, to_goal
    d = d / np.maximum(np.sqrt(d[:, 0] * d[:, 0] + d[:, 1] * d[:, 1]), 1e-12)[:, None]
    perp = np.empty_like(d)
    perp[:, 0], perp[:, 1] = -d[:, 1], d[:, 0]
    offset = np.array([1.0, -1.0]) * params.node_offset
    cand = (pj[:, None, :] + offset[None, :, None] * perp[:, None, :]).reshape(-1, 2)
    is_clear = clear(cand)
    # Blocked candidates (all at once): the nearest agent k (not i, j) whose disk holds q
    # (ties: the first in index order); the midpoint of j and k is the alt node if clear,
    # else j and k form a composite obstacle.
    blocked = np.flatnonzero(~is_clear)
    gap = centers[None, :, :] - cand[blocked, None, :]
    near = np.sqrt(np.sum(gap * gap, axis=-1))                           # (B, N - 1)
    inside = near < radii - 1e-12
    inside[np.arange(blocked.size), blocked // 4] = False                # k != j
    has = inside.any(axis=1)
    k_of = np.argmin(np.where(inside, near, np.inf), axis=1)
    alt = 0.5 * (centers[blocked // 4] + centers[k_of])
    alt_clear = clear(alt)
    status = np.where(is_clear, 0, -1)                                   # 0: Q node, 1: alt, 2: composite
    status[blocked[has]] = np.where(alt_clear[has], 1, 2)
    where = np.full(len(cand), -1)
    where[blocked] = np.arange(blocked.size)
    nodes, labels, composite = [p_i, goal], ["start", "goal"], set()
    for n in np.flatnonzero(status >= 0):
        j = others[n // 4]
        if status[n] == 0:
            nodes.append(cand[n]); labels.append(f"{'QG'[n // 2 % 2]}_{j}{'LR'[n % 2]}")
            continue
        k = others[k_of[where[n]]]
        if status[n] == 1:
            nodes.append(alt[where[n]]); labels.append(f"alt_{min(j, k)}_{max(j, k)}")
        else:
            composite.add((min(j, k), max(j, k)))
    nodes = np.array(nodes)
    # Duplicate alt nodes (from j's and k's side) add nothing: keep each first occurrence
    # (and the start and the goal, however close).
    seen, keep = set(), []
    for n, row in enumerate(map(tuple, np.round(nodes, 9).tolist())):
        if row not in seen or n < 2:
            seen.add(row); keep.append(n)
    nodes, labels = nodes[keep], tuple(labels[n] for n in keep)

    # The edge test is symmetric: each pair u < v once, the crossing test only where the
    # disks are cleared.
    u, v = _node_pairs(len(nodes))
    a, b = nodes[u], nodes[v]
    ok = np.all(_segment_point_distance(a, b, centers) >= radii - 1e-9, axis=-1)
    if composite:
        jk = np.array(sorted(composite))
        tested = np.flatnonzero(ok)
        ok[tested] = ~np.any(_segments_cross(a[tested], b[tested], positions[jk[:, 0]], positions[jk[:, 1]]), axis=-1)
    edges = np.zeros((len(nodes), len(nodes)), bool)
    edges[u, v] = edges[v, u] = ok
    edges[:, 0] = False   # never return to the start
    edges[1, :] = False   # paths end at the goal
    return AgentGraph(nodes, labels, edges, radii, tuple(sorted(composite)))


def neighbourhood(i: int, positions: np.ndarray, goal: np.ndarray, params: PlannerConfig) -> tuple:
    """Agent i's neighbourhood: the other agents its H-signature has entries for (local
    classes, ``PlannerConfig``), in index order. Nearest to i's straight line start -> goal
    first (ties: lower index), at most ``neighbours``, within ``neighbour_radius`` if set;
    every other agent when they are few enough and there is no radius."""
    others = [j for j in range(len(positions)) if j != i]
    radius = params.neighbour_radius
    if len(others) <= params.neighbours and radius <= 0:
        return tuple(others)
    d = _segment_point_distance(positions[i], goal, positions[others])
    order = [n for n in np.argsort(d, kind="stable") if radius <= 0 or d[n] <= radius]
    return tuple(sorted(others[n] for n in order[:params.neighbours]))


def _class_search(graph: AgentGraph, centers: np.ndarray, max_edges: int, work: dict | None = None):
    """Shortest path start -> goal per reachable class; returns {codes: node list}.

    States (node v, partial class c: base-3 digits, one per center) have the key v 3^m + c;
    up to DENSE_STATES of them are indexed by key directly (reached: finite distance), beyond
    that only those reached are stored, sorted by key, so memory and work follow the states
    reached, not the 3^m classes. Rounds of relaxation along one more edge, at most
    ``max_edges``; per state the cheapest transition (ties: the first in key order). ``work``
    (optional) accumulates ``expanded`` (states expanded), ``transitions`` (edges tried) and
    ``states`` (reached).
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
    C = 3 ** m
    powers = 3 ** np.arange(m, dtype=np.int64)
    step_c = tri @ powers   # (V, V): an edge's change of the class index
    zero = (C - 1) // 2  # all digits 0 -> (0+1) * 3^k summed
    delta = nodes[:, None, :] - nodes[None, :, :]
    seg_len = np.sqrt(delta[..., 0] * delta[..., 0] + delta[..., 1] * delta[..., 1])

    def digits(c):
        return (c[:, None] // powers) % 3 - 1

    # reached states: distance, predecessor (node, class); indexed by key directly while the
    # V 3^m states are few (DENSE_STATES: cheaper than searching), else kept sorted by key
    dense = V * C <= DENSE_STATES
    if dense:
        keys = None
        dist = np.full(V * C, np.inf)
        dist[zero] = 0.0
        pred_u, pred_c = np.empty(V * C, np.int64), np.empty(V * C, np.int64)  # read once reached
    else:
        keys = np.array([zero], dtype=np.int64)
        dist = np.zeros(1)
        pred_u, pred_c = np.full(1, -1, dtype=np.int64), np.full(1, -1, dtype=np.int64)
    us, cs, ds = np.zeros(1, np.int64), np.array([zero], np.int64), np.zeros(1)   # the frontier
    expanded = transitions = 0
    for _ in range(max_edges):
        if us.size == 0:
            break
        expanded += us.size
        # Candidate transitions (frontier state, v) along its out-edges, state by state.
        f_idx, target_v = np.nonzero(edges[us])
        source_u = us[f_idx]
        within = np.all(np.abs(digits(cs[f_idx]) + tri[source_u, target_v]) <= 1, axis=-1)
        f_idx, target_v, source_u = f_idx[within], target_v[within], source_u[within]
        transitions += f_idx.size
        if f_idx.size == 0:
            break
        target_c = cs[f_idx] + step_c[source_u, target_v]
        cand = ds[f_idx] + seg_len[source_u, target_v]
        # Per target state, the cheapest transition (ties: the first); states in key order.
        key = target_v * C + target_c
        order = np.lexsort((cand, key))
        sorted_key = key[order]
        first = np.empty(len(order), bool)
        first[0] = True
        np.not_equal(sorted_key[1:], sorted_key[:-1], out=first[1:])
        best = order[first]
        tk, tv, tc, tl, src = key[best], target_v[best], target_c[best], cand[best], f_idx[best]
        if dense:
            better = tl < dist[tk] - 1e-12
            at, src = tk[better], src[better]
            dist[at] = tl[better]
            pred_u[at], pred_c[at] = us[src], cs[src]
        else:
            at = np.searchsorted(keys, tk)
            found = at < len(keys)
            found[found] = keys[at[found]] == tk[found]
            old = np.full(len(tk), np.inf)
            old[found] = dist[at[found]]
            better = tl < old - 1e-12
            update = better & found
            dist[at[update]] = tl[update]
            pred_u[at[update]], pred_c[at[update]] = us[src[update]], cs[src[update]]
            new = better & ~found
            keys = np.insert(keys, at[new], tk[new])
            dist = np.insert(dist, at[new], tl[new])
            pred_u = np.insert(pred_u, at[new], us[src[new]])
            pred_c = np.insert(pred_c, at[new], cs[src[new]])
        go_on = better & (tv != 1)  # the goal is not expanded further
        us, cs, ds = tv[go_on], tc[go_on], tl[go_on]
    if work is not None:
        states = int(np.isfinite(dist).sum()) if dense else len(keys)
        for name, value in (("expanded", expanded), ("transitions", transitions), ("states", states)):
            work[name] = work.get(name, 0) + int(value)

    out = {}
    if dense:
        goal_classes = np.flatnonzero(np.isfinite(dist[C:2 * C]))
    else:
        lo, hi = np.searchsorted(keys, [C, 2 * C])
        goal_classes = keys[lo:hi] - C
    for c, code in zip(goal_classes.tolist(), digits(goal_classes).tolist()):  # in class order
        path, v, cc = [1], 1, c
        while v != 0:
            k = v * C + cc
            k = k if dense else int(np.searchsorted(keys, k))
            v, cc = int(pred_u[k]), int(pred_c[k])
            path.append(v)
        out[tuple(code)] = path[::-1]
    return out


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
