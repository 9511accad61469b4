"""Association primitives: IoU, fusion, greedy conflict resolution, thresholded assignment."""

import numpy as np
import pytest

from croptrack import association
from croptrack.association import (
    fuse_costs,
    fuse_score,
    greedy_match,
    iou_distance,
    linear_assignment,
    within_gate,
)


def test_iou_distance_hand_values():
    a = np.array([[0.0, 0.0, 10.0, 10.0]])
    b = np.array([[0.0, 0.0, 10.0, 10.0], [5.0, 0.0, 15.0, 10.0], [20.0, 20.0, 30.0, 30.0]])
    # identical: IoU 1; half overlap: 50 / 150 = 1/3; disjoint: 0.
    np.testing.assert_allclose(iou_distance(a, b), [[0.0, 2.0 / 3.0, 1.0]])
    assert iou_distance(a[:0], b).shape == (0, 3)


def test_fusion_falls_back_to_motion_where_appearance_is_unknown():
    app = np.array([[0.2, np.nan], [np.inf, 0.4]])
    mot = np.array([[0.4, 0.6], [0.1, 0.8]])
    out = fuse_costs(app, mot, 0.75)
    np.testing.assert_allclose(out[0], [0.75 * 0.2 + 0.25 * 0.4, 0.6])
    assert np.isinf(out[1, 0])
    assert out[1, 1] == pytest.approx(0.75 * 0.4 + 0.25 * 0.8)
    np.testing.assert_allclose(fuse_score(np.array([[0.2]]), np.array([0.5])), [[0.6]])


def _sequential_greedy(cost, valid):
    pairs = sorted((cost[i, j], i, j) for i, j in zip(*np.nonzero(valid), strict=True))
    used_r, used_c, out = set(), set(), []
    for _, i, j in pairs:
        if i not in used_r and j not in used_c:
            out.append((i, j))
            used_r.add(i)
            used_c.add(j)
    return sorted(out)


def test_greedy_takes_the_globally_best_pair_first():
    # Hungarian would take (0,1)+(1,0) = 0.2 + 0.2 = 0.4 < 0.1 + 0.9; greedy takes 0.1 first.
    cost = np.array([[0.1, 0.2], [0.2, 0.9]])
    r, c = greedy_match(cost, np.ones_like(cost, bool))
    assert sorted(zip(r.tolist(), c.tolist(), strict=True)) == [(0, 0), (1, 1)]
    r, c = linear_assignment(cost, 1.0)
    assert sorted(zip(r.tolist(), c.tolist(), strict=True)) == [(0, 1), (1, 0)]


@pytest.mark.parametrize("seed", range(20))
def test_greedy_equals_sequential_greedy_and_never_reuses(seed):
    rng = np.random.default_rng(seed)
    n, m = rng.integers(1, 12, size=2)
    cost = np.round(rng.uniform(size=(n, m)), 1)  # coarse values: many ties
    valid = rng.uniform(size=(n, m)) < 0.6
    r, c = greedy_match(cost, valid)
    assert len(set(r.tolist())) == len(r) and len(set(c.tolist())) == len(c)
    assert valid[r, c].all()
    assert sorted(zip(r.tolist(), c.tolist(), strict=True)) == _sequential_greedy(cost, valid)


@pytest.mark.parametrize("seed", range(10))
def test_greedy_after_the_rounds_run_out_is_still_the_sequential_greedy(monkeypatch, seed):
    # One vectorised round, then the in-order scan: the answer must not change.
    monkeypatch.setattr(association, "GREEDY_ROUNDS", 1)
    rng = np.random.default_rng(100 + seed)
    n, m = rng.integers(2, 15, size=2)
    cost = np.round(rng.uniform(size=(n, m)), 1)
    valid = rng.uniform(size=(n, m)) < 0.7
    r, c = greedy_match(cost, valid)
    assert sorted(zip(r.tolist(), c.tolist(), strict=True)) == _sequential_greedy(cost, valid)


def test_greedy_on_identical_boxes_pairs_each_track_with_its_own_index():
    # 400 identical boxes: every pair ties, so (cost, track, detection) order gives the diagonal;
    # mutual minima accept one pair a round, the scan finishes the other 392 in one pass.
    cost = np.zeros((400, 400))
    r, c = greedy_match(cost, np.ones_like(cost, bool))
    assert sorted(r.tolist()) == list(range(400))
    assert (r == c).all()


def test_greedy_empty():
    r, c = greedy_match(np.zeros((3, 2)), np.zeros((3, 2), bool))
    assert len(r) == len(c) == 0


def test_linear_assignment_threshold_and_gates():
    cost = np.array([[0.3, np.inf], [0.9, 0.85]])
    r, c = linear_assignment(cost, 0.8)
    assert list(zip(r.tolist(), c.tolist(), strict=True)) == [(0, 0)]
    # A gated pair is never taken even when it is the only way to match everything.
    r, c = linear_assignment(np.array([[np.inf]]), 0.8)
    assert len(r) == 0
    assert len(linear_assignment(np.empty((0, 4)), 0.8)[0]) == 0


def _extended_square(cost, thresh):
    """lapjv-style reference: the (n + m) square matrix with thresh / 2 for leaving unmatched."""
    from scipy.optimize import linear_sum_assignment

    n, m = cost.shape
    ext = np.full((n + m, n + m), thresh / 2.0)
    ext[n:, m:] = 0.0
    ext[:n, :m] = np.where(np.isfinite(cost), cost, 1e6)
    r, c = linear_sum_assignment(ext)
    keep = (r < n) & (c < m)
    return ext[r[keep], c[keep]].sum() + thresh * (n + m - 2 * keep.sum()) / 2.0


def test_linear_assignment_without_conflicts_and_with_them():
    # Each track has at most one detection under the threshold and vice versa: all are taken
    # (the shortcut that skips the solver).
    cost = np.array([[0.3, np.inf, 0.95], [0.9, 0.5, np.inf]])
    r, c = linear_assignment(cost, 0.8)
    assert list(zip(r.tolist(), c.tolist(), strict=True)) == [(0, 0), (1, 1)]
    # Both tracks want detection 0: the optimum is 0.2 + 0.15 = 0.35, not the row-wise best
    # choice (0, 0) that would leave track 1 with 0.9 (over the threshold, unmatched).
    cost = np.array([[0.1, 0.2], [0.15, 0.9]])
    r, c = linear_assignment(cost, 0.8)
    assert list(zip(r.tolist(), c.tolist(), strict=True)) == [(0, 1), (1, 0)]


@pytest.mark.parametrize("gated", [0.2, 0.85])  # 0.85: mostly conflict-free, the shortcut
@pytest.mark.parametrize("seed", range(30))
def test_linear_assignment_is_optimal_like_lapjv_extend_cost(seed, gated):
    rng = np.random.default_rng(seed)
    n, m = rng.integers(1, 10, size=2)
    cost = rng.uniform(0, 1.2, size=(n, m))
    cost[rng.uniform(size=(n, m)) < gated] = np.inf
    thresh = 0.8
    r, c = linear_assignment(cost, thresh)
    assert (cost[r, c] < thresh).all()
    assert len(set(r.tolist())) == len(r) and len(set(c.tolist())) == len(c)
    total = cost[r, c].sum() + thresh * (n + m - 2 * len(r)) / 2.0
    assert total == pytest.approx(_extended_square(cost, thresh))


def test_within_gate_is_paper_eq5_strict_centre_distance():
    qc = np.array([[0.0, 0.0], [1000.0, 0.0]])
    gc = np.array([[0.0, 599.0], [0.0, 601.0], [0.0, 600.0]])
    out = within_gate(qc, gc, 600.0)
    # |(0,0)-(0,599)| = 599 < 600 inside; 601 and exactly 600 outside; the second query is
    # more than 1000 px from both.
    assert out.tolist() == [[True, False, False], [False, False, False]]
