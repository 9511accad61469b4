"""The external trackers' adapters: the frame loop's protocol, (M, 8) tracks, and camera-motion
compensation on exactly when frames exist (each package's own argument)."""

from __future__ import annotations

import importlib.util

import numpy as np
import pytest

from croptrack.experiments.adapters import EXTERNAL, make_external
from croptrack.experiments.trackers import SequenceContext

W, H = 320, 180


def _ctx(frames: bool) -> SequenceContext:
    return SequenceContext("seq", 30.0, W, H, features=True, frames=frames)


def _need(name: str) -> None:
    if importlib.util.find_spec(EXTERNAL[name].package) is None:
        pytest.skip(f"{EXTERNAL[name].package} not installed")


def _cmc_on(name: str, tracker: object) -> bool:
    """Whether the package object will compensate camera motion, by its own switches."""
    inner = tracker.tracker  # type: ignore[attr-defined]
    if name == "roboflow:botsort":
        return bool(inner.enable_cmc) and inner.cmc is not None
    if name == "boxmot:deepocsort":
        return not inner.cmc_off and inner.cmc is not None
    return inner.cmc is not None  # BoxMOT BotSort (use_cmc), StrongSort (its ECC)


@pytest.mark.parametrize("name", [n for n, e in EXTERNAL.items() if e.cmc])
@pytest.mark.parametrize("frames", [True, False])
def test_cmc_follows_frames(name: str, frames: bool) -> None:
    _need(name)
    assert _cmc_on(name, make_external(name, _ctx(frames))) is frames


def _frames(n: int) -> list[np.ndarray]:
    """Textured frames panning right by 2 px a frame, so CMC has something to register."""
    rng = np.random.default_rng(0)
    world = rng.integers(0, 255, (H, W + 2 * n, 3), dtype=np.uint8)
    return [np.ascontiguousarray(world[:, 2 * i : 2 * i + W]) for i in range(n)]


@pytest.mark.parametrize("name", list(EXTERNAL))
@pytest.mark.parametrize("frames", [True, False])
def test_adapter_speaks_the_protocol(name: str, frames: bool) -> None:
    _need(name)
    tracker = make_external(name, _ctx(frames))
    boxes = np.array([[20, 30, 60, 90], [150, 40, 200, 120], [250, 10, 300, 70]], float)
    rng = np.random.default_rng(1)
    feats = rng.normal(size=(3, 16)).astype(np.float32)
    images = _frames(8)
    for round_ in range(2):  # reset() starts a new video: the same ids again
        ids = []
        for i in range(8):
            dets = np.column_stack([boxes - [2 * i, 0, 2 * i, 0], np.full(3, 0.9), np.zeros(3)])
            dets = np.vstack([dets, [5, 5, 5, 9, 0.9, 0]])  # zero width: BoxMOT never sees it
            use = np.vstack([feats, feats[:1]]) if EXTERNAL[name].features else None
            out = tracker.update(dets, features=use, frame=images[i] if frames else None)
            assert out.ndim == 2 and out.shape[1] == 8
            index = out[:, 7].astype(int)
            last = 3 if name.startswith("boxmot:") else 4
            assert np.all((index >= -1) & (index < last)), out
            known = index >= 0
            if name.startswith("roboflow:"):  # their boxes are the detections themselves
                np.testing.assert_allclose(out[known, :4], dets[index[known], :4], atol=1e-4)
            assert np.all(out[:, 4] >= 1) and np.all(out[:, 6] == 0)
            ids.append(sorted(out[:, 4].tolist()))
        if round_ == 0:
            first = ids
            tracker.reset()
        else:
            assert ids == first
    assert any(len(i) == 3 for i in first), first
