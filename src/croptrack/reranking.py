"""k-reciprocal re-ranking of appearance distances (Zhong et al., CVPR 2017) and the spatial gate.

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
    """Squared Euclidean distance of unit vectors divided by 4: (1 - cos) / 2, in [0, 1]."""
    d = 0.5 - 0.5 * (a @ b.T)
    return np.clip(d, 0.0, 1.0, out=d)


DENSE_UP_TO = 1024  # samples; beyond, the 0/1 set matrices are sparse (a few % non-zero)


@functools.cache
def _tolerance(dtype: np.dtype) -> float:
    """Distances closer than this are ties (ten rounding steps of the dtype)."""
    return 10 * float(np.finfo(dtype).resolution)


def _neighbour_sets(dist: np.ndarray, ks: tuple[int, ...]) -> list[np.ndarray]:
    """For each k, boolean (n, n): j is among the k + 1 nearest of i (self included).

    Ties at the k-th distance (equal to within rounding) are all neighbours, so the sets never
    depend on sample order: identical features are each other's neighbours wherever they stand.
    """
    n = dist.shape[1]
    k_max = min(max(ks), n - 1)
    nearest = np.partition(dist, k_max, axis=1)[:, : k_max + 1]
    nearest.sort(axis=1)
    tol = _tolerance(dist.dtype)
    sets = [dist <= nearest[:, min(k, n - 1), None] + tol for k in ks]
    for s in sets:  # a sample is its own nearest neighbour even when not of unit length
        s.flat[:: n + 1] = True
    return sets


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
    nn_k1, nn_half, nn_k2 = _neighbour_sets(dist, (k1, int(np.around(k1 / 2)), k2 - 1))

    # k-reciprocal sets R(i, k1), expanded by every member c whose R(c, k1/2) overlaps R(i, k1)
    # by more than two thirds of R(c, k1/2). Set sizes are counted by products of 0/1 matrices
    # (exact in floating point), dense for the few hundred samples of a frame, sparse beyond.
    recip = nn_k1 & nn_k1.T
    half = nn_half & nn_half.T
    as_matrix = _dense if n <= DENSE_UP_TO else _sparse
    recip_m, half_m = as_matrix(recip, dist.dtype), as_matrix(half, dist.dtype)
    overlap = _product(recip_m, half_m.T)  # [i, c] = |R(i) & R_half(c)|
    take = recip & (overlap > (2.0 / 3.0) * half.sum(axis=1)[None, :])
    expanded = recip | (_product(as_matrix(take, dist.dtype), half_m) > 0)

    # Gaussian-weighted encoding V, rows summing to one, then local query expansion over the
    # k2 nearest neighbours.
    v = _encoding(expanded, dist, nn_k2 if k2 > 1 else None, sparse=as_matrix is _sparse)

    # Jaccard distance of encodings: sum(min) = 1 - L1 / 2 since every row sums to one.
    if pairs is None:
        dense = v.toarray() if isinstance(v, csr_array) else v
        l1 = cdist(dense[:nq], dense[nq:], "cityblock")
    else:
        l1 = np.full((nq, n - nq), np.nan, dtype=dist.dtype)
        q, g = np.nonzero(pairs)
        rows = np.unique(np.concatenate([q, nq + g]))
        needed = _dense_rows(v, rows)
        qi, gi = np.searchsorted(rows, q), np.searchsorted(rows, nq + g)
        step = max(1, 2_000_000 // n)  # bounded memory for thousands of boxes
        for s in range(0, len(q), step):
            part = slice(s, s + step)
            l1[q[part], g[part]] = np.abs(needed[qi[part]] - needed[gi[part]]).sum(axis=1)
    shared = 1.0 - 0.5 * l1
    jaccard = 1.0 - shared / (2.0 - shared)
    final = (1.0 - lambda_) * jaccard + lambda_ * dist[:nq, nq:]
    return np.clip(final, 0.0, 1.0).astype(dist.dtype, copy=False)


def _encoding(
    expanded: np.ndarray, dist: np.ndarray, nn_k2: np.ndarray | None, sparse: bool
) -> np.ndarray | csr_array:
    """V: exp(-d) over each expanded set, rows normalised, averaged over the k2 neighbours.

    Sparse for large sets: a row has a few dozen non-zeros, so the dense (n, n) products and
    temporaries would cost far more than the work.
    """
    if not sparse:
        weights = np.where(expanded, np.exp(-dist), 0.0).astype(dist.dtype, copy=False)
        v = weights / weights.sum(axis=1, keepdims=True)
        if nn_k2 is not None:
            v = (nn_k2.astype(dist.dtype) @ v) / nn_k2.sum(axis=1, keepdims=True)
        return v
    r, c = np.nonzero(expanded)
    w = np.exp(-dist[r, c])
    w /= np.bincount(r, weights=w, minlength=len(dist))[r]
    v = csr_array((w, (r, c)), shape=dist.shape, dtype=dist.dtype)
    if nn_k2 is not None:
        v = (csr_array(nn_k2, dtype=dist.dtype) @ v).tocsr()
        v.data /= np.repeat(nn_k2.sum(axis=1), np.diff(v.indptr)).astype(dist.dtype)
    return v


def _dense_rows(v: np.ndarray | csr_array, rows: np.ndarray) -> np.ndarray:
    """Rows of V as a dense array."""
    return v[rows].toarray() if isinstance(v, csr_array) else v[rows]


def _dense(mask: np.ndarray, dtype: np.dtype) -> np.ndarray:
    return mask.astype(dtype)


def _sparse(mask: np.ndarray, dtype: np.dtype) -> csr_array:
    return csr_array(mask, dtype=dtype)


def _product(a: np.ndarray | csr_array, b: np.ndarray | csr_array) -> np.ndarray:
    """a @ b as a dense array, whichever of the two is sparse."""
    out = a @ b
    return out.toarray() if hasattr(out, "toarray") else np.asarray(out)


def within_gate(query_centres: np.ndarray, gallery_centres: np.ndarray, delta: float) -> np.ndarray:
    """(Nq, Ng) bool: box centres closer than delta pixels (the condition of paper eq. 5)."""
    gap = query_centres[:, None, :] - gallery_centres[None, :, :]
    return np.einsum("qgk,qgk->qg", gap, gap) < delta * delta


def spatial_gate(
    distance: np.ndarray, query_centres: np.ndarray, gallery_centres: np.ndarray, delta: float
) -> np.ndarray:
    """Paper eq. 5: keep d where the box centres are closer than delta pixels, else +inf."""
    return np.where(within_gate(query_centres, gallery_centres, delta), distance, np.inf)
