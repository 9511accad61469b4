"""Feature cache files named by what decides the features, so that a changed input is recomputed.

A sequence's features depend on its det.txt rows, the embedder's name and options, and the
model file the embedder runs. The experiments and `croptrack tune` cache features per sequence;
keyed on the names alone, `onnx:model.onnx` replaced by another model under the same name
reused the old model's features. The key hashes the bytes of each file (streamed: a model of
any size is read in 1 MiB pieces) and the embedder's options.
"""

from __future__ import annotations

import hashlib
import json
import re
from collections.abc import Callable, Mapping
from pathlib import Path
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:
    import numpy as np

__all__ = ["cache_features", "features_cache_file", "features_key", "file_digest", "model_files"]

_CHUNK = 1 << 20


def file_digest(path: str | Path) -> str:
    """SHA-256 hex digest of the file's bytes, read in pieces."""
    digest = hashlib.sha256()
    with Path(path).open("rb") as fh:
        for chunk in iter(lambda: fh.read(_CHUNK), b""):
            digest.update(chunk)
    return digest.hexdigest()


def model_files(embedder: str, det: str | Path) -> list[Path]:
    """The files besides det.txt whose bytes decide `embedder`'s features: the model of
    `onnx:PATH`, the MobileNetV2 weights of `mobilenet*`, the .npy of `precomputed`; none for
    `hsv` (no model)."""
    prefix, sep, rest = embedder.partition(":")
    if sep and prefix == "onnx":
        return [Path(rest.strip())]
    if embedder.startswith("mobilenet"):
        from croptrack.appearance.mobilenet import weights_path

        return [weights_path()]
    if embedder == "precomputed":
        from croptrack.appearance.precomputed import features_file

        return [features_file(det)]
    return []


def features_key(det: str | Path, embedder: str, options: Mapping[str, Any] | None = None) -> str:
    """A hex digest of det.txt's bytes, the embedder's name and `options` (its crop size and
    such, as given to `get_embedder`), and the bytes of its model files. A model file that is
    missing keys as missing: building the embedder then says so."""
    digest = hashlib.sha256()
    parts = [embedder, json.dumps(dict(options or {}), sort_keys=True, default=str)]
    for path in [Path(det), *model_files(embedder, det)]:
        parts.append(file_digest(path) if path.is_file() else f"missing:{path}")
    if embedder.startswith("mobilenet"):  # the graph built from the weights has a version
        from croptrack.appearance.mobilenet import BUILD_VERSION

        parts.append(f"build:{BUILD_VERSION}")
    digest.update("\n".join(parts).encode())
    return digest.hexdigest()


def features_cache_file(
    folder: str | Path,
    det: str | Path,
    embedder: str,
    options: Mapping[str, Any] | None = None,
) -> Path:
    """`folder/<seq>-<embedder>-<key>.npy` for the features of det.txt `det` (the sequence
    being the folder above its det/ folder); see `features_key`."""
    det = Path(det)
    safe = re.sub(r"[^A-Za-z0-9_.-]+", "_", embedder)[:60]
    key = features_key(det, embedder, options)[:16]
    return Path(folder) / f"{det.parent.parent.name}-{safe}-{key}.npy"


def cache_features(path: str | Path, compute: Callable[[], np.ndarray]) -> bool:
    """Save `compute()`'s features at `path` (a `features_cache_file`) unless they are there
    already; whether they were computed now. Written atomically: a stopped run leaves none."""
    import numpy as np

    from croptrack.files import atomic_path

    if Path(path).is_file():
        return False
    features = compute()
    with atomic_path(Path(path)) as tmp:  # keeps .npy, so np.save adds no second one
        np.save(tmp, features)
    return True
