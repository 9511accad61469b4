"""Every camera-motion estimator recovers the true camera motion of rendered sequences.

The renderer (`croptrack.data.synth`) writes the exact homography of each frame pair into
camera.txt (previous frame's pixels -> this frame's, exact on the background plane). Each
estimator runs over a small rendered sequence as the tracker would call it: this frame's BGR
image, this frame's det.txt boxes (noise level B: jittered boxes, misses, false boxes) and, as
the tracks' predictions, the previous frame's ground-truth boxes (a zero-velocity prediction).

Error per frame pair, in pixels of the 320 x 180 frame:
- frame estimators (sparse-flow, orb, auto): the largest displacement of the four image corners
  between the estimated warp and the true one;
- detections (a translation from boxes alone): the mean displacement of the previous frame's
  box centres (the points it is estimated from) between the estimated and the true warp.

Three renders, one sequence each, 30 frames, seed 0:
- cotton-robot-step3: overhead cotton, a robot's stop-and-go drive, every 3rd frame kept (a
  10 fps recording). At frame step 1 the robot is still pulling away from rest during the
  first second, the identity would be off by only ~0.5-1 px, too little to tell a working
  estimator from a broken one.
- grapes-drone: the side view of a vine row from a drone (pan, shake, distance change). The
  leaves and bunches hang in front of the row plane, so there is parallax the plane's
  homography does not describe: the frame estimators are least exact here.
- cotton-drone-step3: overhead cotton, a drone's flight (turns, zoom, shake) at every 3rd
  frame: a similarity motion of 10-20 px per frame, which the translation-only detections
  estimator can only approximate.

Tolerances are bounds on the median and the 90th percentile over the frame pairs, plus the
share of frame pairs that get an estimate. They were set from measurements (seed 0 values next
to each bound, plus the spread over seeds 1-4, and 1-10 for grapes-drone) with margin of about
2x or more on seed 0; every bound still holds on the other seeds measured except where noted.
`test_identity_is_clearly_worse` shows each bound would fail an estimator that returned the
identity (a property of these renders: seed 4's slower grapes drone moves only ~5 px per frame).
Runtime: about 10 s on the 2-core dev machine under a load of ~5 (8 s of CPU, rendering half).
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import cv2
import numpy as np
import pytest

from croptrack.cmc import get_camera_motion
from croptrack.data.synth import read_camera_motion, render_split
from croptrack.io.mot import load_sequence, tlwh_to_xyxy

W, H, N_FRAMES, SEED = 320, 180, 30, 0

CASES = {
    "cotton-robot-step3": {"preset": "cotton", "camera": "robot", "frame_step": 3},
    "grapes-drone": {"preset": "grapes", "camera": "drone", "frame_step": 1},
    "cotton-drone-step3": {"preset": "cotton", "camera": "drone", "frame_step": 3},
}
ESTIMATORS = ("sparse-flow", "orb", "auto", "detections")

# (case, estimator): (median bound, 90th-percentile bound) in px. Comments: measured on seed 0
# as median / p90 (max), then the worst median / p90 over the other seeds measured.
TOLERANCE = {
    # robot, step 3. Identity: corners 8.86 / 11.13, centres 8.43 / 10.35.
    ("cotton-robot-step3", "sparse-flow"): (0.5, 1.0),  # 0.20 / 0.40 (0.66); seeds 1-4 0.30 / 0.58
    ("cotton-robot-step3", "orb"): (0.6, 1.0),  # 0.26 / 0.45 (0.57); seeds 1-4 0.32 / 0.50
    ("cotton-robot-step3", "auto"): (0.5, 1.0),  # = sparse-flow (it registers every frame)
    ("cotton-robot-step3", "detections"): (0.75, 1.25),  # 0.37 / 0.56 (0.80); 0.39 / 0.59
    # drone over the vine row, step 1: parallax of leaves and bunches. Identity: corners
    # 11.18 / 12.46, centres 9.50 / 10.46.
    ("grapes-drone", "sparse-flow"): (1.25, 2.0),  # 0.69 / 0.97 (1.11); seeds 1-10 0.88 / 1.15
    # orb: seeds 1-10 reach 1.16 / 2.00, except seed 2 at 1.88 / 3.65 (would fail these bounds)
    ("grapes-drone", "orb"): (1.75, 3.0),  # 0.77 / 1.03 (1.35)
    ("grapes-drone", "auto"): (1.25, 2.0),  # = sparse-flow
    ("grapes-drone", "detections"): (2.5, 3.5),  # 1.54 / 2.25 (3.38); seeds 1-10 1.56 / 2.26
    # drone over cotton, step 3: rotation and zoom. Identity: corners 15.79 / 18.14, centres
    # 15.10 / 16.96.
    ("cotton-drone-step3", "sparse-flow"): (1.0, 1.75),  # 0.40 / 0.73 (0.88); 0.60 / 1.05
    ("cotton-drone-step3", "orb"): (1.0, 1.75),  # 0.48 / 0.83 (0.97); seeds 1-4 0.64 / 0.97
    # auto: sparse-flow misses one frame pair, which the detections fill in (1.59 px)
    ("cotton-drone-step3", "auto"): (1.0, 1.75),  # 0.41 / 0.75 (1.59); seeds 1-4 0.60 / 1.05
    ("cotton-drone-step3", "detections"): (1.25, 2.0),  # 0.60 / 0.96 (1.18); 0.68 / 1.31
}
# Share of the 29 frame pairs with an estimate: 1.0 everywhere measured, except sparse-flow on
# cotton-drone-step3 (28 of 29; RANSAC's inliers fall short once).
MIN_ESTIMATED = 0.9
# The identity's median error must exceed each p90 bound (hence each median bound) by this
# factor, so that an estimator returning the identity fails both. Measured: 2.7x for grapes-drone
# detections (9.50 px against 3.5), 3.7x for grapes-drone orb (11.18 against 3.0), >= 5.6x else.
IDENTITY_FACTOR = 2.0


@dataclass(frozen=True)
class Rendered:
    frames: list[np.ndarray]  # BGR, frame f at index f - 1
    dets: list[np.ndarray]  # (N, 5) x1, y1, x2, y2, score of frame f at index f - 1
    tracks: list[np.ndarray]  # (T, 4) ground-truth boxes of frame f - 1 at index f - 1
    motion: dict[int, np.ndarray]  # camera.txt: frame f-1 pixels -> frame f


@pytest.fixture(scope="module", params=sorted(CASES))
def rendered(request, tmp_path_factory) -> tuple[str, Rendered]:
    """One rendered sequence per case, once per module (pytest groups the tests by case)."""
    case = request.param
    out = tmp_path_factory.mktemp(f"cmc-{case}")
    kw = CASES[case]
    (seq_dir,) = render_split(
        kw["preset"],
        out,
        n_sequences=1,
        seed=SEED,
        n_frames=N_FRAMES,
        width=W,
        height=H,
        camera=kw["camera"],
        frame_step=kw["frame_step"],
    )
    seq = load_sequence(seq_dir)
    assert seq.info is not None and seq.gt is not None and seq.det is not None
    img_dir = Path(seq_dir) / seq.info.im_dir
    ext = seq.info.im_ext
    frames = [cv2.imread(str(img_dir / f"{f:06d}{ext}")) for f in range(1, N_FRAMES + 1)]
    assert all(im is not None and im.shape == (H, W, 3) for im in frames)
    dets, tracks = [], []
    for f in range(1, N_FRAMES + 1):
        d = seq.det[seq.det[:, 0] == f]
        dets.append(np.column_stack([tlwh_to_xyxy(d[:, 2:6]), d[:, 6]]))
        g = seq.gt[seq.gt[:, 0] == f - 1]
        tracks.append(tlwh_to_xyxy(g[:, 2:6]))
    motion = read_camera_motion(seq_dir)
    assert sorted(motion) == list(range(1, N_FRAMES + 1))
    return case, Rendered(frames, dets, tracks, motion)


def _warp(h: np.ndarray, pts: np.ndarray) -> np.ndarray:
    p = np.column_stack([pts, np.ones(len(pts))]) @ h.T
    return p[:, :2] / p[:, 2:3]


CORNERS = np.array([[0, 0], [W - 1, 0], [0, H - 1], [W - 1, H - 1]], np.float64)


def _error(est: np.ndarray, true: np.ndarray, centres: np.ndarray | None) -> float:
    """Corner error (max over the 4 corners) or, given box centres, the mean centre error."""
    pts = CORNERS if centres is None else centres
    e = np.linalg.norm(_warp(est, pts) - _warp(true, pts), axis=1)
    return float(e.max() if centres is None else e.mean())


def _centres(boxes: np.ndarray) -> np.ndarray:
    return (boxes[:, :2] + boxes[:, 2:4]) / 2


def errors(name: str, seq: Rendered) -> np.ndarray:
    """(N_FRAMES - 1,) error of each frame pair 2..N, NaN where the estimator had none."""
    est = get_camera_motion(name)
    assert est is not None
    boxes = name == "detections"
    out = []
    for f in range(1, N_FRAMES + 1):
        i = f - 1
        h = est.estimate(seq.frames[i], seq.dets[i], seq.tracks[i])
        if f == 1:
            continue  # no previous frame: nothing to recover
        centres = _centres(seq.tracks[i]) if boxes else None
        out.append(np.nan if h is None else _error(h, seq.motion[f], centres))
    return np.array(out)


@pytest.mark.parametrize("name", ESTIMATORS)
def test_estimator_recovers_rendered_camera_motion(rendered, name: str) -> None:
    case, seq = rendered
    err = errors(name, seq)
    ok = err[np.isfinite(err)]
    med_bound, p90_bound = TOLERANCE[case, name]
    summary = (
        f"{case} {name}: estimated {len(ok)}/{len(err)}, "
        f"median {np.median(ok):.3f}, p90 {np.percentile(ok, 90):.3f}, max {ok.max():.3f} px"
    )
    assert len(ok) >= MIN_ESTIMATED * len(err), summary
    assert np.median(ok) <= med_bound, summary
    assert np.percentile(ok, 90) <= p90_bound, summary


def test_identity_is_clearly_worse(rendered) -> None:
    # The camera really moves: an estimator returning the identity (or nothing useful) would
    # fail every bound above, for the corners and for the box centres alike.
    case, seq = rendered
    for centres in (False, True):
        err = []
        for f in range(2, N_FRAMES + 1):
            pts = _centres(seq.tracks[f - 1]) if centres else None
            err.append(_error(np.eye(3), seq.motion[f], pts))
        for name in ESTIMATORS:
            if centres != (name == "detections"):
                continue
            p90_bound = TOLERANCE[case, name][1]
            assert np.median(err) >= IDENTITY_FACTOR * p90_bound, (case, name, np.median(err))
