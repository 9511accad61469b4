"""EMA multi-prototype feature bank (paper eq. 7).

Each track keeps P prototypes e_p, updated with different momenta alpha_p:
e_p <- alpha_p e_p + (1 - alpha_p) f. Low momentum follows the newest crop, high momentum
remembers the track's long-run look; matching takes the nearest prototype, so one of them can
fit whether the object was just occluded or has slowly changed under new light.

Banks are stacked over tracks: (T, P, D) with a count of updates per track (T,).
"""

from __future__ import annotations

import numpy as np


def unit_features(features: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(N, D) float32 features as unit rows, and which rows carry a feature (not all zero).

    One pass computes the norms, which also tell whether any entry is NaN or inf (then the sum
    of squares is not finite; a finite entry too large to square is checked in float64).
    Embedders normalise with it too (croptrack.appearance.base.l2_normalise).
    """
    with np.errstate(over="ignore", invalid="ignore"):  # inf or NaN: told below
        norm = np.sqrt(np.vecdot(features, features))  # half of einsum's time at 24 x 1024
    if not np.isfinite(norm).all():
        if not np.isfinite(features).all():
            raise ValueError("features contain NaN or inf")
        norm = np.sqrt(np.einsum("nd,nd->n", features, features, dtype=np.float64))
    has = norm > 1e-12
    if has.all():  # the usual case: a plain division, no masked write into a zeroed array
        unit = features / norm[:, None]
    else:
        unit = np.divide(features, norm[:, None], out=np.zeros_like(features), where=has[:, None])
    return unit.astype(np.float32, copy=False), has


def new_banks(features: np.ndarray, n_prototypes: int) -> np.ndarray:
    """Banks for new tracks: every prototype starts as the first (N, D) feature."""
    return np.repeat(features[:, None, :], n_prototypes, axis=1)


def update_banks(
    banks: np.ndarray, features: np.ndarray, alphas: np.ndarray, renormalise: bool = True
) -> np.ndarray:
    """Eq. 7 for T tracks at once, in place on `banks` (T, P, D), which is also returned.

    Re-normalised so that cosine distances to the prototypes stay comparable across tracks. The
    tracker's prototypes and features are unit rows, so the new norm follows from one dot product
    per prototype, |a e + (1 - a) f|^2 = a^2 + (1 - a)^2 + 2 a (1 - a) e.f: one scaled sum, two
    passes over the bank fewer than normalising the sum afterwards.
    """
    keep = alphas.astype(banks.dtype, copy=False)[None, :]  # (1, P) weights of e and of f
    take = 1.0 - keep
    if renormalise:
        dots = np.vecdot(banks, features[:, None, :])  # (T, P) e.f
        norm = np.sqrt(np.maximum(keep * keep + take * take + 2.0 * keep * take * dots, 1e-24))
        keep, take = keep / norm, take / norm
    banks *= keep[..., None]
    banks += take[..., None] * features[:, None, :]
    return banks


def learn(
    banks: np.ndarray,
    counts: np.ndarray,
    rows: np.ndarray,
    features: np.ndarray,
    alphas: np.ndarray,
    renormalise: bool = True,
) -> None:
    """Eq. 7 in place for the tracks `rows` of (T, P, D) `banks`, one (len(rows), D) unit
    feature each; a bank's first feature (`counts` 0) fills all its prototypes. Counts += 1."""
    seen = counts[rows]
    counts[rows] = seen + 1
    fresh = seen == 0
    if fresh.any():  # rare: a track's first feature normally fills its bank at birth
        banks[rows[fresh]] = new_banks(features[fresh], len(alphas))
        rows, features = rows[~fresh], features[~fresh]
    # One gather (`take`: cheaper than fancy indexing) and one scatter of (P, D) rows: the
    # update is memory-bound, a few passes over (rows, P, D) float32.
    banks[rows] = update_banks(banks.take(rows, axis=0), features, alphas, renormalise)


def gallery(
    counts: np.ndarray, n_prototypes: int, distinct_only: bool = True
) -> tuple[np.ndarray, np.ndarray]:
    """Gallery entries of T banks as (track position, prototype) index pairs, grouped by track.

    Tracks with no feature yet contribute nothing. With `distinct_only`, a track seen once
    contributes one entry rather than P identical copies, which would otherwise fill the
    k-nearest-neighbour lists of re-ranking with duplicates.
    """
    p = n_prototypes
    n_entries = np.where(counts <= 0, 0, np.where((counts == 1) & distinct_only, 1, p))
    mask = np.arange(p)[None, :] < n_entries[:, None]
    rows, protos = np.nonzero(mask)
    return rows, protos


def prototype_slots(owner: np.ndarray, n_tracks: int, n_prototypes: int) -> np.ndarray:
    """(n_tracks, P) gallery column of each track's prototypes, -1 where a track has fewer."""
    slots = np.full((n_tracks, n_prototypes), -1, dtype=np.intp)
    if len(owner):
        first = np.searchsorted(owner, owner)  # owner is grouped: start of each entry's group
        slots[owner, np.arange(len(owner)) - first] = np.arange(len(owner))
    return slots


def nearest_prototype(
    banks: np.ndarray, counts: np.ndarray, tracks: np.ndarray, features: np.ndarray
) -> np.ndarray:
    """Cosine distance of each (K, D) unit feature to the nearest prototype of its track.

    Pairwise, for the K candidate pairs of an association step only (a few per detection): far
    cheaper than the full detection-to-gallery product. A bank not yet filled (count 0) gives
    nan; one seen once holds P copies of its feature, whose minimum is that feature's distance.
    """
    dots = np.matmul(banks[tracks], features[:, :, None])[..., 0]  # (K, P)
    dist = np.minimum(np.maximum(1.0 - dots.max(axis=1, initial=-np.inf), 0.0), 2.0)
    return np.where(counts[tracks] > 0, dist, np.nan)


def min_over_prototypes(distance: np.ndarray, slots: np.ndarray) -> np.ndarray:
    """(Nq, G) query-to-entry distances to (n_tracks, Nq) track-to-query: min over prototypes.

    Tracks without entries get nan (appearance unknown).
    """
    padded = np.concatenate([distance, np.full((len(distance), 1), np.inf)], axis=1)
    best = padded[:, slots].min(axis=2).T  # slot -1 reads the +inf column
    best[np.isinf(best)] = np.nan
    return best
