"""EMA prototype bank (paper eq. 7)."""

import numpy as np
import pytest

from croptrack.prototypes import (
    gallery,
    min_over_prototypes,
    nearest_prototype,
    new_banks,
    prototype_slots,
    unit_features,
    update_banks,
)


def test_update_is_equation_7_per_prototype():
    f0 = np.array([[1.0, 0.0]])
    f1 = np.array([[0.0, 1.0]])
    alphas = np.array([0.1, 0.5, 0.9])
    bank0 = new_banks(f0, 3)
    bank = update_banks(bank0, f1, alphas, renormalise=False)
    assert bank is bank0  # updated in place
    # e_p = alpha_p * f0 + (1 - alpha_p) * f1
    np.testing.assert_allclose(bank[0], [[0.1, 0.9], [0.5, 0.5], [0.9, 0.1]])
    unit = update_banks(new_banks(f0, 3), f1, alphas)
    np.testing.assert_allclose(np.linalg.norm(unit[0], axis=1), 1.0)
    np.testing.assert_allclose(unit[0, 1], [np.sqrt(0.5), np.sqrt(0.5)])


def test_renormalised_update_matches_normalising_the_sum():
    # The norm comes from e.f (unit rows); 200 float32 steps stay within 1e-5 of the sum
    # normalised explicitly, and unit.
    rng = np.random.default_rng(3)
    alphas = np.array([0.1, 0.5, 0.9], dtype=np.float32)

    def unit(x):
        return (x / np.linalg.norm(x, axis=-1, keepdims=True)).astype(np.float32)

    look = rng.normal(size=64)
    first = unit(look + rng.normal(size=(4, 64)))
    fast, slow = new_banks(first, 3), new_banks(first, 3).astype(np.float64)
    for _ in range(200):
        f = unit(look + rng.normal(size=(4, 64)))
        update_banks(fast, f, alphas)
        slow = alphas[None, :, None] * slow + (1 - alphas)[None, :, None] * f[:, None, :]
        slow /= np.linalg.norm(slow, axis=2, keepdims=True)
    assert fast.dtype == np.float32
    np.testing.assert_allclose(fast, slow, atol=1e-5)
    np.testing.assert_allclose(np.linalg.norm(fast, axis=2), 1.0, atol=1e-5)


def test_gallery_skips_copies_and_empty_banks():
    counts = np.array([0, 1, 4])
    rows, protos = gallery(counts, 3, distinct_only=True)
    assert rows.tolist() == [1, 2, 2, 2] and protos.tolist() == [0, 0, 1, 2]
    rows, _ = gallery(counts, 3, distinct_only=False)
    assert rows.tolist() == [1, 1, 1, 2, 2, 2]


def test_min_over_prototypes():
    dist = np.array([[0.5, 0.2, 0.9, 0.4], [0.1, 0.3, 0.8, 0.7]])  # 2 queries, 4 entries
    owner = np.array([0, 0, 2, 2])  # track 1 has no entries
    slots = prototype_slots(owner, 3, 3)
    assert slots.tolist() == [[0, 1, -1], [-1, -1, -1], [2, 3, -1]]
    out = min_over_prototypes(dist, slots)
    np.testing.assert_allclose(out[0], [0.2, 0.1])
    assert np.isnan(out[1]).all()
    np.testing.assert_allclose(out[2], [0.4, 0.7])


def test_unit_features_rows_zero_rows_and_huge_values():
    feats = np.array([[3.0, 4.0], [0.0, 0.0], [1e30, 1e30]], dtype=np.float32)
    unit, has = unit_features(feats)
    assert unit.dtype == np.float32
    np.testing.assert_allclose(unit, [[0.6, 0.8], [0.0, 0.0], [0.5**0.5, 0.5**0.5]], rtol=1e-6)
    assert has.tolist() == [True, False, True]
    for bad in (np.nan, np.inf):
        feats[1, 0] = bad
        with pytest.raises(ValueError, match="NaN or inf"):
            unit_features(feats)


def test_nearest_prototype_is_the_pairwise_minimum_cosine_distance():
    banks = np.array([[[1.0, 0.0], [0.0, 1.0]], [[0.0, 0.0], [0.0, 0.0]]], dtype=np.float32)
    counts = np.array([4, 0])
    feats = np.array([[0.6, 0.8], [-1.0, 0.0], [0.6, 0.8]], dtype=np.float32)
    got = nearest_prototype(banks, counts, np.array([0, 0, 1]), feats)
    # 1 - max(0.6, 0.8); 1 - max(-1, 0); a bank never filled has no appearance
    np.testing.assert_allclose(got[:2], [0.2, 1.0], atol=1e-6)
    assert np.isnan(got[2])


def test_unit_features_plain_division_equals_the_masked_one():
    """Without all-zero rows the division is unmasked; the rows come out bit for bit the same."""
    feats = np.random.default_rng(0).normal(size=(24, 64)).astype(np.float32)
    unit, has = unit_features(feats)
    masked, _ = unit_features(np.concatenate([feats, np.zeros((1, 64), np.float32)]))
    assert has.all()
    np.testing.assert_array_equal(unit, masked[:-1])
