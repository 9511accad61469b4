"""Degenerate but legal frames: hundreds of identical boxes (and features) stay bounded and
keep their identities (issue 11, class 7; the time per frame is in benchmarks/track_speed.py)."""

import numpy as np
import pytest

from croptrack import CropTrack, TrackerConfig, reranking
from croptrack.stages import CANDIDATES_PER_DETECTION, cap_candidates


def test_candidate_lists_are_capped_and_spread_over_tied_tracks():
    pairs = np.ones((40, 40), bool)
    capped = cap_candidates(pairs, np.zeros((40, 40)))
    assert (capped.sum(axis=0) == CANDIDATES_PER_DETECTION).all()
    # Ties: detection j keeps tracks j .. j + 15 (mod 40), so every track is someone's candidate
    # and the diagonal is available to the greedy resolution.
    assert np.flatnonzero(capped[:, 0]).tolist() == list(range(16))
    assert np.flatnonzero(capped[:, 30]).tolist() == [*range(6), *range(30, 40)]
    assert capped.diagonal().all()


def test_cap_keeps_the_cheapest_and_leaves_small_lists_alone():
    rng = np.random.default_rng(0)
    motion = rng.uniform(size=(30, 3))
    pairs = np.ones((30, 3), bool)
    pairs[:, 2] = False
    pairs[:5, 2] = True  # 5 candidates: under the cap, untouched
    capped = cap_candidates(pairs, motion)
    for j in (0, 1):
        assert set(np.flatnonzero(capped[:, j])) == set(np.argsort(motion[:, j])[:16])
    assert (capped[:, 2] == pairs[:, 2]).all()
    assert pairs.sum() == 65  # the input is not modified


def test_neighbour_sets_of_identical_features_are_bounded():
    dist = np.zeros((300, 300), np.float32)
    sets = reranking._neighbour_sets(dist, (20, 10, 5))
    sizes = sets.sum(axis=2)
    assert sizes.max(axis=1).tolist() == [85, 44 + 1, 24 + 1]  # TIES_UP_TO * (k + 1), and self
    assert sets[:, np.arange(300), np.arange(300)].all()  # self is still its own neighbour
    small = reranking._neighbour_sets(np.zeros((50, 50), np.float32), (20, 10, 5))
    assert small[0].all()  # 50 samples, under the bound of k1 = 20: every tie still counts


@pytest.mark.parametrize("preset", ["default", "croptrack", "reference"])
def test_identical_boxes_and_features_keep_their_ids(preset):
    n = 150
    cfg = TrackerConfig() if preset == "default" else TrackerConfig.preset(preset)
    tracker = CropTrack(cfg)
    dets = np.tile([100.0, 100.0, 150.0, 150.0, 0.9, 0.0], (n, 1))
    feats = np.tile(np.ones(16, np.float32), (n, 1))
    first = tracker.update(dets, feats)
    assert len(first) == n
    for _ in range(3):
        out = tracker.update(dets, feats)
        assert len(out) == n
        assert sorted(out[:, 4].tolist()) == sorted(first[:, 4].tolist())
        assert sorted(out[:, 7].tolist()) == list(range(n))  # each box reported once
