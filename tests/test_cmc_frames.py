"""Frame camera-motion estimators recover a known warp of a textured image.

Frames are views of a larger seeded texture (no black borders), the second one moved by a
known similarity about the frame centre: a shift of tens of pixels, 1.5 degrees, scale 1.02.
The error is the largest distance between the estimated and true positions of the four image
corners. Tolerances, decided by hand: 1.0 px for sparse-flow and 1.5 px for orb (its keypoints
sit on whole pixels of a downscaled image); benchmarks/cmc_speed.py measures a mean of about
0.07 and 0.2 px, a max of 0.2 and 0.6 px.
"""

from __future__ import annotations

import cv2
import numpy as np
import pytest

from croptrack.cmc import CAMERA_MOTION, CameraMotion
from croptrack.cmc.frames import OrbMotion, SparseFlowMotion
from croptrack.errors import ConfigError
from scenes import smooth_noise

W, H = 640, 480
TOLERANCE = {"sparse-flow": 1.0, "orb": 1.5}
NO_DETS = np.empty((0, 5))
NO_TRACKS = np.empty((0, 4))


def texture(h: int, w: int, seed: int) -> np.ndarray:
    """Seeded BGR texture: smoothed noise at two scales plus random blobs."""
    rng = np.random.default_rng(seed)
    grey = smooth_noise(rng, h, w)
    for _ in range(h * w // 3000):
        centre = (int(rng.integers(w)), int(rng.integers(h)))
        cv2.circle(grey, centre, int(rng.integers(3, 12)), float(rng.uniform(-70, 70)), -1)
    grey = cv2.GaussianBlur(grey, (0, 0), 1.0) + 128.0
    return np.repeat(np.clip(grey, 0, 255).astype(np.uint8)[:, :, None], 3, axis=2)


CANVAS = texture(int(H * 1.6), int(W * 1.6), seed=1)


def similarity(shift: tuple[float, float], angle_deg: float, scale: float, w=W, h=H):
    """3x3 rotation and scale about the frame centre, then a shift."""
    a = np.deg2rad(angle_deg)
    lin = scale * np.array([[np.cos(a), -np.sin(a)], [np.sin(a), np.cos(a)]])
    centre = np.array([(w - 1) / 2, (h - 1) / 2])
    m = np.eye(3)
    m[:2, :2] = lin
    m[:2, 2] = centre - lin @ centre + np.asarray(shift)
    return m


def view(pose: np.ndarray, w: int = W, h: int = H, canvas: np.ndarray = CANVAS) -> np.ndarray:
    """The frame a camera with `pose` (3x3, canvas -> frame pixels) sees."""
    return cv2.warpAffine(canvas, pose[:2], (w, h), borderMode=cv2.BORDER_REFLECT)


def start_pose(w: int = W, h: int = H, canvas: np.ndarray = CANVAS) -> np.ndarray:
    pose = np.eye(3)
    pose[:2, 2] = [-(canvas.shape[1] - w) / 2, -(canvas.shape[0] - h) / 2]
    return pose


MOVE = similarity((24.0, -13.0), 1.5, 1.02)


def corner_error(est: np.ndarray, true: np.ndarray, w: int = W, h: int = H) -> float:
    corners = np.array([[0, 0, 1], [w - 1, 0, 1], [0, h - 1, 1], [w - 1, h - 1, 1]], float).T
    a, b = est @ corners, true @ corners
    return float(np.hypot(*(a[:2] / a[2] - b[:2] / b[2])).max())


ESTIMATORS = {"sparse-flow": SparseFlowMotion, "orb": OrbMotion}


@pytest.fixture(params=sorted(ESTIMATORS))
def name(request) -> str:
    return request.param


def test_registered_factories_build_frame_estimators():
    for key, cls in ESTIMATORS.items():
        est = CAMERA_MOTION[key](30.0)
        assert isinstance(est, cls) and isinstance(est, CameraMotion)
        assert est.uses_frames is True


def test_recovers_known_warp(name):
    est = ESTIMATORS[name]()
    pose = start_pose()
    assert est.estimate(view(pose), NO_DETS, NO_TRACKS) is None  # first frame
    warp = est.estimate(view(MOVE @ pose), NO_DETS, NO_TRACKS)
    assert warp is not None and warp.shape == (3, 3)
    assert corner_error(warp, MOVE) < TOLERANCE[name]


def test_follows_a_sequence(name):
    """Frames 3+ reuse the followed points (sparse-flow) or fresh matches (orb)."""
    est = ESTIMATORS[name]()
    rng = np.random.default_rng(3)
    pose = start_pose()
    est.estimate(view(pose), NO_DETS, NO_TRACKS)
    for _ in range(6):
        step = similarity(tuple(rng.uniform(-25, 25, 2)), rng.uniform(-1.5, 1.5), 1.01)
        pose = step @ pose
        warp = est.estimate(view(pose), NO_DETS, NO_TRACKS)
        assert warp is not None and corner_error(warp, step) < TOLERANCE[name]


def test_masked_moving_object_does_not_pull_the_estimate(name):
    """An object over half the frame moves 60 px against the background; its box is masked."""
    obj = texture(300, 420, seed=7)
    (x0, y0), (dx, dy) = (60, 80), (60, 20)

    def frame_with_object(pose: np.ndarray, x: int, y: int) -> tuple[np.ndarray, np.ndarray]:
        frame = view(pose)
        frame[y : y + 300, x : x + 420] = obj
        return frame, np.array([[x, y, x + 420, y + 300, 0.9]], float)

    pose = start_pose()
    first = frame_with_object(pose, x0, y0)
    second = frame_with_object(MOVE @ pose, x0 + dx, y0 + dy)
    est = ESTIMATORS[name]()
    est.estimate(first[0], first[1], NO_TRACKS)
    warp = est.estimate(second[0], second[1], NO_TRACKS)
    assert warp is not None and corner_error(warp, MOVE) < TOLERANCE[name]
    # The check has teeth: unmasked, the object wins or spoils the fit.
    blind = ESTIMATORS[name]()
    blind.estimate(first[0], NO_DETS, NO_TRACKS)
    unmasked = blind.estimate(second[0], NO_DETS, NO_TRACKS)
    assert unmasked is None or corner_error(unmasked, MOVE) > 5.0


def test_boxes_over_the_whole_frame_fall_back_to_all_features(name):
    """Boxes hiding all the background: the (static) crops' texture is used instead."""
    est = ESTIMATORS[name]()
    pose = start_pose()
    dets = np.array([[0, 0, W, H, 0.9]], float)
    est.estimate(view(pose), dets, NO_TRACKS)
    warp = est.estimate(view(MOVE @ pose), dets, NO_TRACKS)
    assert warp is not None and corner_error(warp, MOVE) < TOLERANCE[name]


def test_none_frame_leaves_state_untouched(name):
    est = ESTIMATORS[name]()
    pose = start_pose()
    assert est.estimate(None, NO_DETS, NO_TRACKS) is None
    assert est.estimate(view(pose), NO_DETS, NO_TRACKS) is None
    assert est.estimate(None, NO_DETS, NO_TRACKS) is None
    warp = est.estimate(view(MOVE @ pose), NO_DETS, NO_TRACKS)
    assert warp is not None and corner_error(warp, MOVE) < TOLERANCE[name]


def test_reset_forgets_the_previous_frame(name):
    est = ESTIMATORS[name]()
    pose = start_pose()
    est.estimate(view(pose), NO_DETS, NO_TRACKS)
    est.reset()
    assert est.estimate(view(MOVE @ pose), NO_DETS, NO_TRACKS) is None
    warp = est.estimate(view(MOVE @ MOVE @ pose), NO_DETS, NO_TRACKS)
    assert warp is not None and corner_error(warp, MOVE) < TOLERANCE[name]


def test_blank_frames_give_none(name):
    est = ESTIMATORS[name]()
    pose = start_pose()
    blank = np.full((H, W, 3), 128, np.uint8)
    est.estimate(view(pose), NO_DETS, NO_TRACKS)
    assert est.estimate(blank, NO_DETS, NO_TRACKS) is None  # textured -> blank
    assert est.estimate(blank, NO_DETS, NO_TRACKS) is None  # blank -> blank
    assert est.estimate(view(pose), NO_DETS, NO_TRACKS) is None  # blank -> textured
    warp = est.estimate(view(MOVE @ pose), NO_DETS, NO_TRACKS)  # and it recovers
    assert warp is not None and corner_error(warp, MOVE) < TOLERANCE[name]


def test_size_change_resets(name):
    est = ESTIMATORS[name]()
    est.estimate(view(start_pose()), NO_DETS, NO_TRACKS)
    w2, h2 = 800, 600
    pose = start_pose(w2, h2)
    assert est.estimate(view(pose, w2, h2), NO_DETS, NO_TRACKS) is None
    move = similarity((-18.0, 11.0), -1.0, 0.98, w2, h2)
    warp = est.estimate(view(move @ pose, w2, h2), NO_DETS, NO_TRACKS)
    assert warp is not None and corner_error(warp, move, w2, h2) < TOLERANCE[name]


@pytest.mark.parametrize("downscale", [1.0, 3.0, 4.0])
def test_odd_sizes_and_factors_keep_full_resolution_coordinates(downscale):
    """Odd frame sides and a factor that is not a power of 2 (halving + bilinear step)."""
    w, h = 641, 481
    est = SparseFlowMotion(downscale=downscale, min_side=0)
    pose = start_pose(w, h)
    move = similarity((17.0, 9.0), 1.0, 1.02, w, h)
    est.estimate(view(pose, w, h)[:, :, 0], NO_DETS, NO_TRACKS)  # grey frames work too
    warp = est.estimate(view(move @ pose, w, h)[:, :, 0], NO_DETS, NO_TRACKS)
    assert warp is not None and corner_error(warp, move, w, h) < TOLERANCE["sparse-flow"]


def test_bad_options_are_config_errors():
    with pytest.raises(ConfigError):
        SparseFlowMotion(downscale=0.5)
    with pytest.raises(ConfigError):
        SparseFlowMotion(max_corners=5)
    with pytest.raises(ConfigError):
        OrbMotion(ratio=1.5)
    with pytest.raises(ConfigError):
        OrbMotion(n_features=20, min_inliers=30)  # a shared setting checked against its own
    with pytest.raises(TypeError):
        SparseFlowMotion(ratio=0.5)  # ORB's, not a shared setting


def test_shared_settings_keep_each_estimators_defaults():
    flow, orb = SparseFlowMotion(), OrbMotion(border=0.1)
    assert (flow.downscale, flow.ransac_threshold) == (4.0, 2.0)
    assert (orb.downscale, orb.ransac_threshold) == (2.0, 3.0)
    assert (orb.border, orb.min_inliers, orb.min_side) == (0.1, flow.min_inliers, flow.min_side)


def test_auto_falls_back_to_orb_on_the_same_two_frames_when_flow_fails(monkeypatch):
    """Where sparse flow gives no warp (a jump past Lucas-Kanade's reach at a low frame rate),
    `auto` matches ORB features of the same two frames before it falls back to the boxes."""
    from croptrack.cmc.auto import AutoMotion

    est = AutoMotion()
    flow = est.frames.estimate

    def failing(frame, dets, tracks):
        flow(frame, dets, tracks)  # follows the frames (and keeps its image) but finds no warp
        return None

    monkeypatch.setattr(est.frames, "estimate", failing)
    pose = start_pose()
    move = similarity((60.0, -30.0), 1.5, 1.02)
    assert est.estimate(view(pose), NO_DETS, NO_TRACKS) is None  # first frame, no boxes
    warp = est.estimate(view(move @ pose), NO_DETS, NO_TRACKS)
    assert warp is not None and corner_error(warp, move) < TOLERANCE["orb"]
    est.reset()  # forgets the previous image: the next frame has nothing to match against
    assert est.estimate(view(pose), NO_DETS, NO_TRACKS) is None
