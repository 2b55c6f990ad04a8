"""The heuristic prefilter (paper Algorithm 2): score joint homotopy combinations, keep top-K.

* Step 5: each path is resampled to P points *by time*: index t is the same instant for every
  agent (a path's points are v_ref * dt apart, i.e. one per dt; past its end an agent waits at
  its goal). The time grid spans the longest candidate path.
* Step 6: length L (summed over the resampled points) and smoothness S_smooth (sum of squared
  turning angles between resampled segments) per path; both add over agents.
* Steps 7-8: at each t, the proximity graph joins agents closer than d_th; the proximity cost
  is (1/P) sum_t sum_{components C, |C| >= 2} |C|. An agent is in a component of size >= 2
  exactly when it has a neighbour within d_th, so per combination it is
  (1/P) sum_i popcount(OR_j close_ij), with close_ij a bit mask over t for the pair's paths.
* Step 9: S = lambda_L L + lambda_P S_prox + lambda_S S_smooth.
* Steps 10-13: the K lowest scores (ties broken by combination index, so equal inputs give
  equal outputs).

All combinations are scored with numpy, in blocks, from per-path features and per
pair-of-paths bit masks: the Cartesian product is never materialized as paths. Past ``SMALL``
combinations the agents are split in two halves and each agent's proximity bits tabulated
per half (``_halves``), so a combination costs O(N) words; the few within rounding of the
k-th are then scored again exactly, so the result is that of scoring each one on its own.
"""

from __future__ import annotations

import dataclasses as dc
from itertools import combinations
from typing import Sequence

import numpy as np

from ..config import PrefilterConfig
from .planner import HomotopyPath

CHUNK = 1 << 18
SMALL = 1024  # prefilter_top_k scores up to this many combinations directly


@dc.dataclass(frozen=True, eq=False)
class JointCandidate:
    """One element of Pi_top: a path per agent, its prefilter score and the score's terms."""

    def __deepcopy__(self, memo):  # immutable: Drake's Value clones share it
        return self

    paths: tuple            # (HomotopyPath per agent)
    score: float
    choice: tuple           # index of each agent's path in its Pi_valid^i
    length: float
    proximity: float
    smoothness: float

    @property
    def joint_class(self) -> tuple:
        """The joint H-signature: per agent, its codes w.r.t. the others (hashable)."""
        return tuple(p.codes for p in self.paths)

    def signatures(self, names: Sequence[str]) -> dict:
        """{agent name: {other agent name: "CW" | "CCW" | "S"}}."""
        return {names[p.agent]: p.signature(names) for p in self.paths}


def resample_by_time(points: np.ndarray, times: np.ndarray, dt: float) -> np.ndarray:
    """Position at each time of ``times`` for a path whose k-th point is reached at k dt."""
    return resample_paths_by_time([points], times, dt)[0]


def resample_paths_by_time(paths: Sequence[np.ndarray], times: np.ndarray, dt: float) -> np.ndarray:
    """``resample_by_time`` of several paths (of any lengths) at once: (M, P, 2)."""
    n = np.array([len(p) for p in paths])
    last = (n - 1)[:, None]
    start = (np.cumsum(n) - n)[:, None]       # each path's first row in the stacked points
    points = np.concatenate(paths)
    k = np.minimum(np.maximum(times / dt, 0.0)[None, :], last)
    lo = np.floor(k).astype(int)
    hi = np.minimum(lo + 1, last)
    w = (k - lo)[..., None]
    return (1.0 - w) * points[start + lo] + w * points[start + hi]


def path_features(resampled: np.ndarray) -> tuple[float, float]:
    """(length, smoothness) of one resampled path (P, 2)."""
    seg = resampled[1:] - resampled[:-1]
    lengths = np.sqrt(seg[:, 0] * seg[:, 0] + seg[:, 1] * seg[:, 1])
    moving = seg[lengths > 1e-9]
    if len(moving) < 2:
        return float(lengths.sum()), 0.0
    heading = np.arctan2(moving[:, 1], moving[:, 0])
    change = heading[1:] - heading[:-1]
    turn = np.arctan2(np.sin(change), np.cos(change))
    return float(lengths.sum()), float((turn * turn).sum())


def _pack_bits(close: np.ndarray) -> np.ndarray:
    """Bool (..., P) -> uint64 words (..., W)."""
    P = close.shape[-1]
    W = (P + 63) // 64
    padded = np.zeros(close.shape[:-1] + (W * 64,), dtype=bool)
    padded[..., :P] = close
    bits = padded.reshape(close.shape[:-1] + (W, 64)).astype(np.uint64)
    return (bits << np.arange(64, dtype=np.uint64)).sum(axis=-1, dtype=np.uint64)


@dc.dataclass(frozen=True)
class ScoringTables:
    """Everything the score of a combination needs, per path and per pair of paths."""

    counts: tuple           # |Pi_valid^i|
    base: list              # per agent: (M_i,) lambda_L L + lambda_S S_smooth
    length: list
    smooth: list
    masks: dict             # (i, j), i < j: (M_i, M_j, W) uint64 proximity bits
    resampled: list         # per agent: (M_i, P, 2)
    times: np.ndarray
    fixed_masks: dict = dc.field(default_factory=dict)  # (i, f): (M_i, W) bits near predicted agent f
    num_fixed: int = 0


def scoring_tables(per_agent: Sequence[Sequence[HomotopyPath]], params: PrefilterConfig,
                   dt: float, fixed: np.ndarray | None = None) -> ScoringTables:
    """Steps 5-8 for every path and pair of paths (not per combination). ``fixed`` (F, M, 2):
    predicted agents' positions every dt (not planned for: one trajectory each); they count in
    the proximity graph like any agent."""
    P = params.resample_points
    horizon = max((len(p.points) - 1) * dt for paths in per_agent for p in paths)
    times = np.linspace(0.0, horizon, P)
    resampled = [resample_paths_by_time([p.points for p in paths], times, dt) for paths in per_agent]
    length, smooth, base = [], [], []
    for R in resampled:
        feats = np.array([path_features(r) for r in R])
        length.append(feats[:, 0])
        smooth.append(feats[:, 1])
        base.append(params.lambda_length * feats[:, 0] + params.lambda_smooth * feats[:, 1])
    masks = {}
    for i, j in combinations(range(len(per_agent)), 2):
        d = np.linalg.norm(resampled[i][:, None] - resampled[j][None], axis=-1)  # (Mi, Mj, P)
        masks[(i, j)] = _pack_bits(d < params.proximity_threshold)
    fixed_masks = {}
    fixed = np.zeros((0, 1, 2)) if fixed is None else np.asarray(fixed, float)
    for f, trajectory in enumerate(fixed):
        at = resample_by_time(trajectory, times, dt)                       # (P, 2)
        for i, R in enumerate(resampled):
            fixed_masks[(i, f)] = _pack_bits(np.linalg.norm(R - at[None], axis=-1) < params.proximity_threshold)
    return ScoringTables(tuple(len(p) for p in per_agent), base, length, smooth, masks,
                         resampled, times, fixed_masks, len(fixed))


def _words(tables: ScoringTables) -> int:
    """uint64 words per proximity mask."""
    return (len(tables.times) + 63) // 64


def _score_chunk(tables: ScoringTables, params: PrefilterConfig, flat: np.ndarray):
    choice = np.unravel_index(flat, tables.counts)
    N = len(tables.counts)
    base = sum(tables.base[i][choice[i]] for i in range(N))
    W = _words(tables)
    acc = np.zeros((N + tables.num_fixed, len(flat), W), dtype=np.uint64)
    for (i, j), m in tables.masks.items():
        bits = m.reshape(-1, W).take(choice[i] * m.shape[1] + choice[j], axis=0)  # m[choice[i], choice[j]]
        acc[i] |= bits
        acc[j] |= bits
    for (i, f), m in tables.fixed_masks.items():
        bits = m[choice[i]]
        acc[i] |= bits
        acc[N + f] |= bits
    crowded = np.bitwise_count(acc).sum(axis=(0, 2), dtype=np.int64)
    prox = crowded / params.resample_points
    return base + params.lambda_proximity * prox, prox


def _exact_scores(tables: ScoringTables, params: PrefilterConfig, flat: np.ndarray) -> np.ndarray:
    """Scores of the combinations ``flat`` (flat indices), each on its own, CHUNK at a time."""
    return np.concatenate([_score_chunk(tables, params, flat[s:s + CHUNK])[0]
                           for s in range(0, len(flat), CHUNK)]) if len(flat) else np.zeros(0)


def score_all(tables: ScoringTables, params: PrefilterConfig) -> np.ndarray:
    """Scores of every combination, in flat (row-major) order; only for small products."""
    return _exact_scores(tables, params, np.arange(int(np.prod(tables.counts)), dtype=np.int64))


def _pair_mask(tables: ScoringTables, a: int, b: int) -> np.ndarray:
    """(M_a, M_b, W): the proximity bits of agent a's paths with agent b's."""
    return tables.masks[(a, b)] if a < b else tables.masks[(b, a)].transpose(1, 0, 2)


@dc.dataclass(frozen=True)
class _Halves:
    """The combinations as pairs (r, s), flat index r n_2 + s: r numbers the first ``split``
    agents' choices, s the rest's. Per agent, its proximity bits with its own half (by r or s)
    and, per path of its own, with the other half (by the other index): a combination's
    proximity then costs O(N) words, not the O(N^2) of ``_score_chunk``."""

    sizes: tuple        # (n_1, n_2)
    choice: tuple       # per half: (agents in it, n_h) path index of each agent
    base: tuple         # per half: (n_h,) summed lambda_L L + lambda_S S_smooth
    agents: tuple       # per agent: (its half h, own (n_h, W), other (n_other, M_a, W));
                        # then per predicted agent: (None, bits by r (n_1, W), bits by s (n_2, W))


def _halves(tables: ScoringTables) -> _Halves:
    """The ``_Halves`` of ``tables``: split where the two halves' products of path counts are
    closest, so each table holds about sqrt(total) rows."""
    counts = [int(c) for c in tables.counts]
    N, W = len(counts), _words(tables)
    products = np.cumprod([1] + counts, dtype=np.int64)
    total = int(products[-1])
    split = int(np.argmin([abs(int(products[h]) - total // int(products[h])) for h in range(N + 1)]))
    groups = (range(split), range(split, N))
    choice = tuple(np.indices([counts[i] for i in g]).reshape(len(g), -1) if len(g)
                   else np.zeros((0, 1), dtype=np.int64) for g in groups)
    sizes = tuple(c.shape[1] for c in choice)
    half_of = [0] * split + [1] * (N - split)
    row = [i if i < split else i - split for i in range(N)]
    base = []
    for g, ch in zip(groups, choice):
        b = np.zeros(ch.shape[1])
        for i in g:
            b = b + tables.base[i][ch[row[i]]]
        base.append(b)
    agents = []
    for a in range(N):
        h, o = half_of[a], 1 - half_of[a]
        own = np.zeros((sizes[h], W), dtype=np.uint64)
        for b in groups[h]:
            if b != a:
                own |= _pair_mask(tables, a, b)[choice[h][row[a]], choice[h][row[b]]]
        for f in range(tables.num_fixed):
            own |= tables.fixed_masks[(a, f)][choice[h][row[a]]]
        other = np.zeros((sizes[o], counts[a], W), dtype=np.uint64)
        for b in groups[o]:
            other |= _pair_mask(tables, a, b).transpose(1, 0, 2)[choice[o][row[b]]]
        agents.append((h, own, other))
    for f in range(tables.num_fixed):  # a predicted agent is crowded when a planned one is near
        near = [np.zeros((sizes[h], W), dtype=np.uint64) for h in (0, 1)]
        for a in range(N):
            near[half_of[a]] |= tables.fixed_masks[(a, f)][choice[half_of[a]][row[a]]]
        agents.append((None, *near))
    return _Halves(sizes, choice, tuple(base), tuple(agents))


def _score_rows(tables: ScoringTables, params: PrefilterConfig, halves: _Halves, r0: int, r1: int):
    """Scores (r1 - r0, n_2) of the combinations with first-half index r0 <= r < r1 (flat
    r n_2 + s); the same as ``_score_chunk`` up to rounding (the halves sum the base apart)."""
    n2 = halves.sizes[1]
    crowded = np.zeros((r1 - r0, n2), dtype=np.int64)
    for a, entry in enumerate(halves.agents):
        if entry[0] is None:                       # a predicted agent: bits from both halves
            bits = entry[1][r0:r1, None] | entry[2][None]
        elif entry[0] == 0:                        # its own bits by r, the second half's by (s, path)
            path = halves.choice[0][a][r0:r1]
            bits = entry[1][r0:r1, None] | entry[2][:, path].transpose(1, 0, 2)
        else:                                      # its own bits by s, the first half's by (r, path)
            path = halves.choice[1][a - len(halves.choice[0])]
            bits = entry[1][None] | entry[2][r0:r1][:, path]
        crowded += np.bitwise_count(bits).sum(axis=-1, dtype=np.int64)
    base = halves.base[0][r0:r1, None] + halves.base[1][None, :]
    return base + params.lambda_proximity * (crowded / params.resample_points)


def prefilter_top_k(per_agent: Sequence[Sequence[HomotopyPath]], params: PrefilterConfig,
                    dt: float, k: int | None = None, worst: bool = False,
                    tables: ScoringTables | None = None, fixed=None) -> list[JointCandidate]:
    """Pi_top: the k best (or, with ``worst``, the k worst) combinations, best first
    (``fixed``: see ``scoring_tables``). Every combination is scored (past ``SMALL`` of them by
    ``_score_rows``, block by block, keeping those within rounding of the k-th); the kept are
    scored exactly (``_score_chunk``) and the k best taken, ties by combination index."""
    k = params.top_k if k is None else k
    if k <= 0 or any(len(p) == 0 for p in per_agent):
        return []
    tables = tables or scoring_tables(per_agent, params, dt, fixed)
    total = int(np.prod(tables.counts))
    sign = -1.0 if worst else 1.0
    if total <= SMALL:  # few: score them all exactly at once
        keep_idx = np.arange(total, dtype=np.int64)
    else:
        halves = _halves(tables)
        n1, n2 = halves.sizes
        keep_idx, keep_score = np.zeros(0, dtype=np.int64), np.zeros(0)
        rows = max(1, CHUNK // n2)
        for r0 in range(0, n1, rows):
            r1 = min(r0 + rows, n1)
            idx = np.concatenate([keep_idx, np.arange(r0 * n2, r1 * n2, dtype=np.int64)])
            sc = np.concatenate([keep_score, sign * _score_rows(tables, params, halves, r0, r1).ravel()])
            if len(sc) > k:
                kth = sc[np.argpartition(sc, k - 1)[:k]].max()
                # Keep every combination within rounding of the k-th (ties resolve by index below).
                part = np.flatnonzero(sc <= kth + (1e-9 * (1.0 + abs(kth)) if np.isfinite(kth) else 0.0))
                idx, sc = idx[part], sc[part]
            keep_idx, keep_score = idx, sc
    exact = sign * _exact_scores(tables, params, keep_idx)
    order = np.lexsort((keep_idx, exact))[:k]
    choices = np.transpose(np.unravel_index(keep_idx[order], tables.counts))
    return _candidates(per_agent, tables, params, [tuple(int(c) for c in row) for row in choices])


def _candidates(per_agent, tables: ScoringTables, params: PrefilterConfig, choices) -> list[JointCandidate]:
    """The JointCandidates of ``choices`` (a path index per agent each), scored together."""
    if not choices:
        return []
    score, prox = _score_chunk(tables, params, np.ravel_multi_index(np.transpose(choices), tables.counts))
    return [JointCandidate(
        paths=tuple(per_agent[i][c] for i, c in enumerate(choice)), score=float(score[n]),
        choice=choice, length=float(sum(tables.length[i][c] for i, c in enumerate(choice))),
        proximity=float(prox[n]),
        smoothness=float(sum(tables.smooth[i][c] for i, c in enumerate(choice))))
        for n, choice in enumerate(choices)]


def prefilter_top_k_search(per_agent: Sequence[Sequence[HomotopyPath]], params: PrefilterConfig,
                           dt: float, k: int | None = None,
                           tables: ScoringTables | None = None, fixed=None,
                           work: dict | None = None) -> list[JointCandidate]:
    """The same Pi_top as :func:`prefilter_top_k`, without enumerating the Cartesian product.

    Best-first branch and bound over agents in order: a partial assignment's bound is its
    exact partial score (lengths, smoothness and the proximity of the agents assigned so far;
    adding agents never lowers it) plus, per agent still to assign, its cheapest path counting
    its length-and-smoothness and the proximity bits it already has with the assigned agents'
    paths and the predicted agents (an agent's bits only grow as others are assigned).
    Complete assignments come off the queue in exact score order, ties by combination index,
    so the first k are exactly the exhaustive top-k. ``work`` (optional) accumulates the
    partial assignments ``popped`` and ``pushed`` (|Pi_valid^i| per pop).
    """
    import heapq

    k = params.top_k if k is None else k
    if any(len(p) == 0 for p in per_agent):
        return []
    tables = tables or scoring_tables(per_agent, params, dt, fixed)
    N, F = len(per_agent), tables.num_fixed
    W = _words(tables)
    rest = np.concatenate([np.cumsum([b.min() for b in tables.base][::-1])[::-1], [0.0]])
    scale = params.lambda_proximity / params.resample_points
    # Every path of every agent, stacked (row first[a] + c: agent a's path c): its base score
    # and the proximity bits it has with the paths assigned so far (``pending``).
    first = np.concatenate([[0], np.cumsum(tables.counts)])
    base_all = np.concatenate(tables.base)
    pending0 = np.zeros((first[-1], W), dtype=np.uint64)
    for (a, f), m in tables.fixed_masks.items():
        pending0[first[a]:first[a + 1]] |= m
    # with_path[i][c]: the bits agent i's path c adds to every later agent's paths
    with_path = []
    for i in range(N):
        t = np.zeros((tables.counts[i], first[-1] - first[i + 1], W), dtype=np.uint64)
        for a in range(i + 1, N):
            t[:, first[a] - first[i + 1]:first[a + 1] - first[i + 1]] = tables.masks[(i, a)]
        with_path.append(t)

    def rest_bounds(i, pending):
        """Per path c of agent i: the bound on the agents after i, and their pending bits."""
        after = pending[None, first[i + 1]:] | with_path[i]                  # (M_i, rows, W)
        if after.shape[1] == 0:
            return np.zeros(tables.counts[i]), after
        cost = base_all[first[i + 1]:] + scale * np.bitwise_count(after).sum(axis=-1)
        cheapest = np.minimum.reduceat(cost, first[i + 1:-1] - first[i + 1], axis=1).sum(axis=1)
        # never below the plain bound (rounding): the margin keeps it admissible
        return np.maximum(rest[i + 1], cheapest - 1e-9), after

    # earlier[i][first[j] + cj]: agent i's bits with agent j's path cj (j < i), per path of i
    earlier = []
    for i in range(N):
        t = np.zeros((first[i], tables.counts[i], W), dtype=np.uint64)
        for j in range(i):
            t[first[j]:first[j + 1]] = tables.masks[(j, i)]
        earlier.append(t)
    fixed_of = [np.array([tables.fixed_masks[(i, f)] for f in range(F)], dtype=np.uint64).reshape(
        F, tables.counts[i], W) for i in range(N)]

    def masks_with(choice, masks, i):
        """Per path c of agent i: the proximity masks (F + N, W: the predicted agents', then
        one per agent, 0 if unassigned) after assigning it, and their bit counts."""
        bits = earlier[i][first[np.arange(i)] + np.array(choice, dtype=np.int64)].transpose(1, 0, 2)
        new = np.repeat(masks[None], tables.counts[i], axis=0)               # (M_i, F + N, W)
        new[:, F:F + i] |= bits
        new[:, :F] |= fixed_of[i].transpose(1, 0, 2)
        new[:, F + i] = np.bitwise_or.reduce(np.concatenate([bits, fixed_of[i].transpose(1, 0, 2)], axis=1),
                                             axis=1)
        return new, np.bitwise_count(new).sum(axis=(1, 2), dtype=np.int64)

    pad = (-1,) * N
    heap = [(rest[0], pad, (), 0.0, np.zeros((F + N, W), dtype=np.uint64), pending0)]
    out = []
    popped = pushed = 0
    while heap and len(out) < k:
        bound, _, choice, base, masks, pending = heapq.heappop(heap)
        popped += 1
        i = len(choice)
        if i == N:
            out.append(choice)
            continue
        later, after = rest_bounds(i, pending)
        new, counts = masks_with(choice, masks, i)
        for c in range(tables.counts[i]):
            b = base + tables.base[i][c]
            new_choice = choice + (c,)
            heapq.heappush(heap, (b + scale * int(counts[c]) + later[c], new_choice + pad[i + 1:], new_choice,
                                  b, new[c], np.concatenate([pending[:first[i + 1]], after[c]])))
            pushed += 1
    if work is not None:
        work["popped"] = work.get("popped", 0) + popped
        work["pushed"] = work.get("pushed", 0) + pushed
    return _candidates(per_agent, tables, params, out)
