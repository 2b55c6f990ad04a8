"""Heuristic prefilter (Algorithm 2)."""

import numpy as np
from scipy.sparse.csgraph import connected_components

from drake_homogame.config import PrefilterConfig
from drake_homogame.homotopy.planner import HomotopyPath
from drake_homogame.homotopy.prefilter import prefilter_top_k, score_all, scoring_tables

DT = 0.1


def _straight(agent, y, x0=-3.0, x1=3.0, n_agents=2):
    pts = np.column_stack([np.arange(x0, x1 + 1e-9, 0.05), np.full(int(round((x1 - x0) / 0.05)) + 1, y)])
    others = tuple(j for j in range(n_agents) if j != agent)
    return HomotopyPath(agent, others, (0,) * len(others), pts, pts[[0, -1]], float(x1 - x0))


def test_congested_combination_ranks_below_a_separated_one():
    per_agent = [[_straight(0, 0.5), _straight(0, 3.0)], [_straight(1, 0.0)]]
    top = prefilter_top_k(per_agent, PrefilterConfig(), DT, k=2)
    assert [c.choice for c in top] == [(1, 0), (0, 0)]
    assert top[0].length == top[1].length
    assert top[0].proximity == 0.0 and top[1].proximity == 2.0  # both agents, every instant
    assert top[0].score < top[1].score


def test_k_larger_than_the_set_returns_all_and_equal_inputs_equal_outputs():
    rng = np.random.default_rng(3)
    per_agent = [[_straight(a, y, n_agents=3) for y in rng.uniform(-2, 2, 3)] for a in range(3)]
    top = prefilter_top_k(per_agent, PrefilterConfig(), DT, k=100)
    assert len(top) == 27 and len({c.choice for c in top}) == 27
    assert all(a.score <= b.score for a, b in zip(top, top[1:]))
    again = prefilter_top_k(per_agent, PrefilterConfig(), DT, k=100)
    assert [(c.choice, c.score) for c in top] == [(c.choice, c.score) for c in again]
    worst = prefilter_top_k(per_agent, PrefilterConfig(), DT, k=1, worst=True)
    assert worst[0].score == top[-1].score


def test_proximity_cost_counts_agents_in_components_of_size_two_or_more():
    rng = np.random.default_rng(7)
    params = PrefilterConfig(resample_points=70)  # > 64: two bit words
    n = 4
    per_agent = []
    for a in range(n):
        paths = []
        for _ in range(2):
            pts = np.cumsum(rng.normal(0, 0.05, (60, 2)), axis=0) + rng.uniform(-1.5, 1.5, 2)
            paths.append(HomotopyPath(a, tuple(j for j in range(n) if j != a), (0,) * (n - 1), pts, pts, 1.0))
        per_agent.append(paths)
    tables = scoring_tables(per_agent, params, DT)
    scores = score_all(tables, params)
    for flat in range(2 ** n):
        choice = np.unravel_index(flat, tables.counts)
        R = np.stack([tables.resampled[i][choice[i]] for i in range(n)])  # (n, P, 2)
        crowded = 0
        for t in range(params.resample_points):
            adj = np.linalg.norm(R[:, None, t] - R[None, :, t], axis=-1) < params.proximity_threshold
            np.fill_diagonal(adj, False)
            _, labels = connected_components(adj, directed=False)
            sizes = np.bincount(labels)
            crowded += sizes[sizes >= 2].sum()
        base = sum(tables.base[i][choice[i]] for i in range(n))
        assert np.isclose(scores[flat], base + params.lambda_proximity * crowded / params.resample_points)


def test_branch_and_bound_returns_the_exhaustive_top_k():
    from drake_homogame.benchmarks import planning_configuration
    from drake_homogame.config import Scenario
    from drake_homogame.homotopy import plan_all
    from drake_homogame.homotopy.prefilter import prefilter_top_k_search

    s = Scenario()
    s.planner.max_length_ratio = 3.0  # keep the detours: larger joint sets
    checked = 0
    for n in (3, 4, 5):
        for seed in range(12):
            pos, goals = planning_configuration(n, seed)
            per_agent = plan_all(pos, goals, s.planner, 0.05)
            for k in (1, 4, 10):
                exhaustive = prefilter_top_k(per_agent, s.prefilter, DT, k=k)
                search = prefilter_top_k_search(per_agent, s.prefilter, DT, k=k)
                assert [c.choice for c in search] == [c.choice for c in exhaustive]
                np.testing.assert_allclose([c.score for c in search], [c.score for c in exhaustive])
            checked += int(np.prod([len(p) for p in per_agent])) > 10
    assert checked >= 20


def test_the_split_scoring_of_many_combinations_ranks_as_scoring_each_one(monkeypatch):
    """Past SMALL combinations the prefilter scores them by halves (O(N) words each), block by
    block: the same top K, scores and ties as scoring every combination on its own, predicted
    agents included, and with bases whose sums round differently per half (near-ties)."""
    import dataclasses as dc

    import drake_homogame.homotopy.prefilter as prefilter

    rng = np.random.default_rng(11)
    params = PrefilterConfig(resample_points=70, proximity_threshold=1.0)  # two bit words
    for n, paths_each, num_fixed in ((1, 3, 1), (2, 2, 0), (5, 3, 2), (6, 2, 1)):
        per_agent = []
        for a in range(n):
            walks = [np.cumsum(rng.normal(0, 0.05, (60, 2)), axis=0) + rng.uniform(-1.5, 1.5, 2)
                     for _ in range(paths_each)]
            walks.append(walks[0])  # ties, broken by combination index
            per_agent.append([HomotopyPath(a, tuple(j for j in range(n) if j != a), (0,) * (n - 1), w, w, 1.0)
                              for w in walks])
        fixed = (np.cumsum(rng.normal(0, 0.05, (num_fixed, 60, 2)), axis=1) + rng.uniform(-1, 1, (num_fixed, 1, 2))
                 if num_fixed else None)
        tables = scoring_tables(per_agent, params, DT, fixed)
        decimal = dc.replace(tables, base=[rng.choice([0.1, 0.2, 0.3, 0.7, 1.1, 3.3], c) for c in tables.counts])
        for t, p in ((tables, params), (decimal, dc.replace(params, lambda_proximity=0.0))):
            scores = score_all(t, p)
            halves = prefilter._halves(t)
            np.testing.assert_allclose(prefilter._score_rows(t, p, halves, 0, halves.sizes[0]).ravel(),
                                       scores, rtol=1e-12)
            for chunk in (prefilter.CHUNK, 8):  # one block; many, down to a row each
                monkeypatch.setattr(prefilter, "SMALL", 0)
                monkeypatch.setattr(prefilter, "CHUNK", chunk)
                for k, worst in ((1, False), (4, False), (len(scores) + 5, False), (3, True)):
                    top = prefilter_top_k(per_agent, p, DT, k=k, worst=worst, tables=t)
                    order = np.lexsort((np.arange(len(scores)), -scores if worst else scores))[:k]
                    assert [np.ravel_multi_index(c.choice, t.counts) for c in top] == list(order)
                    assert [c.score for c in top] == list(scores[order])
                monkeypatch.undo()


def test_the_split_scoring_keeps_a_combination_that_only_rounding_puts_past_the_kth(monkeypatch):
    """Bases 0.1 + 0.2 + 0.3 summed per half (0.1 + (0.2 + 0.3) = 0.6) and in agent order
    ((0.1 + 0.2) + 0.3 = 0.6000000000000001) rank two combinations the other way round:
    the exact order must win."""
    import dataclasses as dc

    import drake_homogame.homotopy.prefilter as prefilter

    per_agent = [[_straight(a, 3.0 * a + y, n_agents=3) for y in range(count)] for a, count in enumerate((2, 1, 2))]
    params = PrefilterConfig(lambda_proximity=0.0)
    tables = dc.replace(scoring_tables(per_agent, params, DT),
                        base=[np.array([0.1, 0.3]), np.array([0.2]), np.array([0.3, 0.1])])
    monkeypatch.setattr(prefilter, "SMALL", 0)
    top = prefilter_top_k(per_agent, params, DT, k=2, tables=tables)
    assert [c.choice for c in top] == [(0, 0, 1), (1, 0, 1)]  # 0.4, then 0.3 + 0.2 + 0.1 = 0.6
