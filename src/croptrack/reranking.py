"""k-reciprocal re-ranking of appearance distances (Zhong et al., CVPR 2017).

CropTrack treats the current detections as the query set and the tracks' prototypes as the
gallery. Look-alike crops make raw cosine distances nearly flat; re-ranking asks whether two
samples are in each other's neighbourhoods, which separates identities that raw distances do not.

The whole computation is matrix algebra on the joint set of n = Nq + Ng samples: no loop over
samples. It follows Zhong's algorithm step by step with two documented changes. The original
distance is normalised by a fixed constant instead of by each column's maximum, so that the
result does not depend on which other samples happen to be in the set (with Zhong's column-max
normalisation a set of one query and one gallery entry always gets the same distance whatever
the features, and identical features divide by zero). And samples tied at the k-th distance are
all neighbours, where Zhong's sort keeps whichever comes first.

Degenerate inputs (all finite):
- identical features: d_original = 0 and, since ties at the k-th distance all count as
  neighbours, every sample is in every reciprocal set, so d* = 0;
- one query and one gallery entry, d = ||q - g||^2 / 4: both are each other's neighbours; with
  k2 >= 2 query expansion averages the two encodings, so d_Jaccard = 0 and d* = lambda_ * d;
  with k2 = 1, d* = (1 - lambda_) * (1 - exp(-d)) + lambda_ * d. Either way d* grows with d;
- k1 or k2 larger than the set: neighbourhoods are the whole set (as Zhong's slicing gives);
- an empty query or gallery: an empty (Nq, Ng) matrix.
"""

from __future__ import annotations

import functools

import numpy as np
from scipy.sparse import csr_array
from scipy.spatial.distance import cdist


def original_distance(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Squared Euclidean distance of unit vectors divided by 4: (1 - cos) / 2, in [0, 1].

    In place on the product (the same roundings as 0.5 - 0.5 * a @ b.T, no temporaries).
    """
    d = a @ b.T
    d *= -0.5
    d += 0.5
    return np.clip(d, 0.0, 1.0, out=d)


DENSE_UP_TO = 1024  # samples; beyond, the 0/1 set matrices are sparse (a few % non-zero)


@functools.cache
def _tolerance(dtype: np.dtype) -> float:
    """Distances closer than this are ties (ten rounding steps of the dtype)."""
    return 10 * float(np.finfo(dtype).resolution)


def _neighbour_sets(dist: np.ndarray, ks: tuple[int, ...]) -> np.ndarray:
    """For each k, boolean (n, n): j is among the k + 1 nearest of i (self included).

    Ties at the k-th distance (equal to within rounding) are all neighbours, so the sets never
    depend on sample order: identical features are each other's neighbours wherever they stand.
    One sort finds every k-th distance and one comparison builds all the sets, stacked as
    (len(ks), n, n): a frame's matrices are small enough that numpy's per-call cost dominates.
    """
    n = dist.shape[1]
    if n <= DENSE_UP_TO:  # numpy's vectorised sort beats partition + sort on short rows
        nearest = np.sort(dist, axis=1)
    else:
        nearest = np.partition(dist, min(max(ks), n - 1), axis=1)[:, : max(ks) + 1]
        nearest.sort(axis=1)
    kth = nearest[:, np.minimum(ks, n - 1)]  # (n, len(ks))
    sets = dist <= (kth.T + _tolerance(dist.dtype))[:, :, None]
    _cap_ties(sets, dist, ks)
    # a sample is its own nearest neighbour even when not of unit length
    sets.reshape(len(ks), -1)[:, :: n + 1] = True
    return sets


TIES_UP_TO = 4  # a neighbour set holds at most this many times k + 1 samples


def _cap_ties(sets: np.ndarray, dist: np.ndarray, ks: tuple[int, ...]) -> None:
    """Bound each set at TIES_UP_TO * (k + 1) samples, the nearest (ties: any), plus itself.

    Ties only outgrow the bound in degenerate frames (hundreds of identical features, where
    every sample ties with every other): there, all-ties sets would make every encoding dense
    and re-ranking cubic in the frame's boxes. Below the bound nothing changes.
    """
    for j, k in enumerate(ks):
        cap = TIES_UP_TO * (k + 1)
        rows = (np.count_nonzero(sets[j], axis=1) > cap).nonzero()[0]
        if len(rows):
            keep = np.argpartition(dist[rows], cap - 1, axis=1)[:, :cap]
            sets[j, rows] = False
            sets[j, rows[:, None], keep] = True


def k_reciprocal_distance(
    query: np.ndarray,
    gallery: np.ndarray,
    k1: int = 20,
    k2: int = 6,
    lambda_: float = 0.3,
) -> np.ndarray:
    """Re-ranked distance d* (Nq, Ng) between L2-normalised query and gallery features.

    d* = (1 - lambda_) * d_Jaccard + lambda_ * d_original, where d_Jaccard compares the
    Gaussian-weighted, query-expanded k-reciprocal encodings of the two samples. Computed in
    float64 for float64 input and in float32 otherwise.
    """
    query = np.asarray(query)
    gallery = np.asarray(gallery)
    if query.ndim != 2 or gallery.ndim != 2 or query.shape[1] != gallery.shape[1]:
        raise ValueError(
            f"query and gallery must be 2-D with the same width, got {query.shape} and "
            f"{gallery.shape}"
        )
    dtype = np.result_type(query.dtype, gallery.dtype, np.float32)
    feats = np.concatenate([query, gallery]).astype(dtype, copy=False)
    return rerank(original_distance(feats, feats), len(query), k1, k2, lambda_)


def rerank(
    dist: np.ndarray,
    n_query: int,
    k1: int = 20,
    k2: int = 6,
    lambda_: float = 0.3,
    pairs: np.ndarray | None = None,
) -> np.ndarray:
    """d* from the joint (n, n) original distances of [query; gallery], n_query rows first.

    The tracker calls this directly: it already has the joint distances for its appearance gate,
    and it only needs d* for spatially plausible pairs, so `pairs` (Nq, Ng) bool restricts the
    Jaccard step to those (the others come back as nan).
    """
    if k1 < 1 or k2 < 1 or not 0.0 <= lambda_ <= 1.0:
        raise ValueError(f"need k1 >= 1, k2 >= 1 and 0 <= lambda_ <= 1, got {k1}, {k2}, {lambda_}")
    n = dist.shape[0]
    nq = n_query
    if nq == 0 or nq == n:
        return np.empty((nq, n - nq), dtype=dist.dtype)
    v = _encodings(dist, k1, k2)
    if pairs is None:
        dense = v.toarray() if isinstance(v, csr_array) else v
        l1 = cdist(dense[:nq], dense[nq:], "cityblock")
        return _combine(l1, dist[:nq, nq:], lambda_)
    out = np.full((nq, n - nq), np.nan, dtype=dist.dtype)
    q, g = np.nonzero(pairs)
    if len(q):
        l1 = _pair_l1(v, q, nq + g, dist.dtype)
        out[q, g] = _combine(l1, dist[q, nq + g], lambda_)
    return out


def _pair_l1(
    v: np.ndarray | csr_array, a: np.ndarray, b: np.ndarray, dtype: np.dtype
) -> np.ndarray:
    """L1 distance of the encodings of samples a[i] and b[i]: pair by pair, with no (Nq, Ng)
    matrix (the tracker scores a few pairs per detection, not all of them)."""
    if isinstance(v, csr_array):  # dense rows of just the samples that the pairs read
        rows = np.unique(np.concatenate([a, b]))
        v = v[rows].toarray()
        a, b = np.searchsorted(rows, a), np.searchsorted(rows, b)
    l1 = np.empty(len(a), dtype=dtype)
    step = max(1, 2_000_000 // v.shape[1])  # bounded memory for thousands of boxes
    for s in range(0, len(a), step):
        part = slice(s, s + step)
        l1[part] = np.abs(v[a[part]] - v[b[part]]).sum(axis=1)
    return l1


def _combine(l1: np.ndarray, original: np.ndarray, lambda_: float) -> np.ndarray:
    """d* from the L1 distance of encodings: sum(min) = 1 - L1 / 2 since every row sums to one."""
    shared = 1.0 - 0.5 * l1
    jaccard = 1.0 - shared / (2.0 - shared)
    final = (1.0 - lambda_) * jaccard + lambda_ * original
    return np.clip(final, 0.0, 1.0).astype(original.dtype, copy=False)


def _encodings(dist: np.ndarray, k1: int, k2: int) -> np.ndarray | csr_array:
    """Query-expanded k-reciprocal encodings V (n, n) of every sample, rows summing to one."""
    n = dist.shape[0]
    sets = _neighbour_sets(dist, (k1, int(np.around(k1 / 2)), k2 - 1))

    # k-reciprocal sets R(i, k1) and R_half(i, k1/2) (symmetric: row c is column c), and R(i)
    # expanded by every member c whose R_half(c) overlaps R(i) by more than two thirds of
    # R_half(c). Set sizes are counted by products of 0/1 matrices (exact in floating point),
    # dense for the few hundred samples of a frame, sparse beyond.
    sym = sets[:2] & sets[:2].transpose(0, 2, 1)
    recip, half = sym
    as_matrix = _dense if n <= DENSE_UP_TO else _sparse
    if as_matrix is _dense:
        recip_m, half_m = sym.astype(dist.dtype)  # one cast for both
        size = half_m.sum(axis=1)
    else:
        recip_m, half_m = _sparse(recip, dist.dtype), _sparse(half, dist.dtype)
        size = half.sum(axis=1)
    overlap = _product(recip_m, half_m)  # [i, c] = |R(i) & R_half(c)|
    # overlap is a whole number, so "> 2/3 |R_half(c)|" is "> floor(2/3 |R_half(c)|)", which
    # compares without casting the matrix to float64
    more = np.floor((2.0 / 3.0) * size.astype(np.float64)).astype(dist.dtype)
    take = recip & (overlap > more)
    expanded = recip | (_product(as_matrix(take, dist.dtype), half_m) > 0)

    # Gaussian-weighted encoding V, rows summing to one, then local query expansion over the
    # k2 nearest neighbours.
    return _encoding(expanded, dist, sets[2] if k2 > 1 else None, sparse=as_matrix is _sparse)


def _encoding(
    expanded: np.ndarray, dist: np.ndarray, nn_k2: np.ndarray | None, sparse: bool
) -> np.ndarray | csr_array:
    """V: exp(-d) over each expanded set, rows normalised, averaged over the k2 neighbours.

    Sparse for large sets: a row has a few dozen non-zeros, so the dense (n, n) products and
    temporaries would cost far more than the work.
    """
    if not sparse:
        v = np.exp(-dist)
        v *= expanded  # exp(-d) is finite: times 0/1 is where(expanded, exp(-d), 0)
        v /= v.sum(axis=1, keepdims=True)
        if nn_k2 is not None:  # averaged in float64, as dividing by the integer counts gives
            count = np.count_nonzero(nn_k2, axis=1).astype(np.float64)
            v = np.divide(nn_k2.astype(dist.dtype) @ v, count[:, None])
        return v
    r, c = np.nonzero(expanded)
    w = np.exp(-dist[r, c])
    w /= np.bincount(r, weights=w, minlength=len(dist))[r]
    v = csr_array((w, (r, c)), shape=dist.shape, dtype=dist.dtype)
    if nn_k2 is not None:
        v = (csr_array(nn_k2, dtype=dist.dtype) @ v).tocsr()
        v.data /= np.repeat(nn_k2.sum(axis=1), np.diff(v.indptr)).astype(dist.dtype)
    return v


def _dense(mask: np.ndarray, dtype: np.dtype) -> np.ndarray:
    return mask.astype(dtype)


def _sparse(mask: np.ndarray, dtype: np.dtype) -> csr_array:
    return csr_array(mask, dtype=dtype)


def _product(a: np.ndarray | csr_array, b: np.ndarray | csr_array) -> np.ndarray:
    """a @ b as a dense array, whichever of the two is sparse."""
    out = a @ b
    return out.toarray() if hasattr(out, "toarray") else np.asarray(out)
