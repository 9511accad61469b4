"""Valid output always, and inputs the tracker cannot take refused in one line (issue 25).

The property: whatever the detections, every preset's rows are finite boxes with x2 > x1 and
y2 > y1, positive integer ids (each once a frame) and det_index -1 or a row of the input. The
streams are seeded random walks with what real detectors and cameras do to them: misses,
false boxes, jitter, boxes that shrink to nothing, zero-size boxes, empty frames, objects that
cross (occlusions) and jumps of the camera; and the real strawberry tracks degraded by the
detection-noise protocol, which is where FastTracker's occluded tracks wrote negative widths.
"""

from __future__ import annotations

import functools
import logging
from importlib import resources
from pathlib import Path

import numpy as np
import pytest

from croptrack import kalman
from croptrack.appearance.base import CropEmbedder
from croptrack.cmc import CAMERA_MOTION
from croptrack.config import TrackerConfig
from croptrack.data.perturb import NoiseParams, perturb
from croptrack.errors import ConfigError, InputError
from croptrack.io.mot import (
    frame_index,
    read_det,
    read_features,
    read_results,
    write_results,
    xyxy_to_tlwh,
)
from croptrack.tracker import CropTrack

PRESET_NAMES = sorted(
    p.name.removesuffix(".yaml")
    for p in resources.files("croptrack.presets").iterdir()
    if p.name.endswith(".yaml")
)
STRAWBERRY = Path(__file__).parents[2] / "shared/data/strawberry-gt/aiwei_1/gt/gt.txt"
DIM = 16  # feature width of the synthetic streams


def _noisy_stream(seed: int, n_frames: int = 70):
    """(dets (N, 5), features (N, DIM), frame or None) a frame: 10 objects on random walks.

    Object 1 sits on object 0 and shrinks 3 px a frame, then hides behind it (missed) for
    frames at a time: an occlusion as FastTracker detects it; three more objects shrink by
    20 % a frame until their boxes are specks. Boxes are jittered and missed; false boxes, a
    zero-width and a 1e-9-wide box are added; some frames are empty; the camera jumps by
    hundreds of pixels now and then. Rows are shuffled, so order carries no identity.
    """
    rng = np.random.default_rng(seed)
    n = 10
    centre = rng.uniform(150, 850, (n, 2))
    size = rng.uniform(20, 90, (n, 2))
    size[0], size[1] = 150.0, 100.0
    velocity = rng.normal(0, 3, (n, 2))
    looks = rng.normal(size=(n, DIM))
    specks = np.arange(n) >= n - 3
    camera = np.zeros(2)
    for f in range(n_frames):
        if rng.random() < 0.05:
            yield np.empty((0, 5)), np.empty((0, DIM)), None
            continue
        if rng.random() < 0.05:
            camera += rng.normal(0, 250, 2)
        velocity += rng.normal(0, 1.5, (n, 2))
        centre += velocity
        centre[1] = centre[0] + rng.normal(0, 5, 2)
        size[1] = np.maximum(size[1] - 3.0, 4.0) if f % 30 else 100.0
        size[specks] *= 0.8
        wh = size * np.exp(rng.normal(0, 0.1, (n, 2)))
        xy = centre + camera + rng.normal(0, 0.05, (n, 2)) * wh
        seen = rng.random(n) > 0.15
        seen[1] &= f % 30 < 15  # behind object 0 half the time
        k = rng.poisson(2)
        false_xy = rng.uniform(0, 1000, (k, 2))
        false_wh = rng.uniform(5, 80, (k, 2))
        boxes = np.vstack(
            [
                np.hstack([xy - wh / 2, xy + wh / 2])[seen],
                np.hstack([false_xy, false_xy + false_wh]),
                [[50, 50, 50, 90], [300, 300, 300 + 1e-9, 340]],  # zero and 1e-9 wide
            ]
        )
        scores = rng.uniform(0.3, 1.0, len(boxes))
        feats = np.vstack(
            [looks[seen] + rng.normal(0, 0.3, (seen.sum(), DIM)), rng.normal(size=(k + 2, DIM))]
        )
        order = rng.permutation(len(boxes))
        frame = rng.integers(0, 256, (90, 160, 3), np.uint8) if seed % 2 else None
        yield np.column_stack([boxes, scores])[order], feats[order], frame


def _assert_valid(out: np.ndarray, n_dets: int) -> None:
    assert out.ndim == 2 and out.shape[1] == 8
    assert np.isfinite(out).all()
    assert (out[:, 2] > out[:, 0]).all() and (out[:, 3] > out[:, 1]).all()
    ids, det_index = out[:, 4], out[:, 7]
    assert (ids >= 1).all() and (ids == np.round(ids)).all()
    assert len(np.unique(ids)) == len(ids)
    assert (det_index == np.round(det_index)).all()
    assert ((det_index == -1) | ((det_index >= 0) & (det_index < n_dets))).all()
    matched = det_index[det_index >= 0]
    assert len(np.unique(matched)) == len(matched)


def test_the_presets_are_listed_from_the_package():
    assert "default" in PRESET_NAMES and "fasttracker" in PRESET_NAMES
    assert len(PRESET_NAMES) >= 12


@pytest.mark.parametrize("preset", PRESET_NAMES)
@pytest.mark.parametrize(
    "seed", [1, 4, 5]
)  # each wrote an empty box before (fasttracker, reference)
def test_every_preset_writes_valid_boxes_on_noisy_streams(preset, seed):
    """At 60 fps, where tracks coast twice as many frames as at 30 (frame counts are scaled)."""
    config = TrackerConfig.preset(preset).replace(frame_rate=60.0)
    tracker = CropTrack(config)
    for dets, feats, frame in _noisy_stream(seed):
        given = feats if config.appearance_metric != "none" else None
        out = tracker.update(dets, given, frame=frame)
        _assert_valid(out, len(dets))
        _assert_valid(tracker.tentative, len(dets))


@functools.cache
def _strawberry_det() -> np.ndarray:
    """aiwei_1's first 600 frames degraded hard (jitter of 30 % of a box, 30 % missed, half
    as many false boxes): the stream whose FastTracker output held width -2.82."""
    if not STRAWBERRY.is_file():
        pytest.skip(f"real strawberry tracks not found at {STRAWBERRY}")
    rows = [line.split(",") for line in STRAWBERRY.read_text().split()]
    gt = np.array([[float(r[0]), float(r[2]), *map(float, r[3:7]), 1, 1, 1] for r in rows])
    gt = gt[gt[:, 0] < 625]
    noise = NoiseParams(ln_prob=0.8, fn_rate=0.3, fp_rate=0.5, centre_sigma=0.3, scale_sigma=0.3)
    return perturb(gt, noise, width=1280, height=720, seed=2)


@pytest.mark.parametrize("preset", PRESET_NAMES)
def test_every_preset_writes_results_eval_reads_on_real_strawberry_tracks(preset, tmp_path):
    det = _strawberry_det()
    tracker = CropTrack(TrackerConfig.preset(preset).replace(frame_rate=60.0))
    by_frame = frame_index(det[:, 0].astype(int))
    rows = []
    for f in range(25, int(det[:, 0].max()) + 1):
        d = det[by_frame.get(f, [])]
        out = tracker.update(np.column_stack([d[:, 2:4], d[:, 2:4] + d[:, 4:6], d[:, 6]]))
        _assert_valid(out, len(d))
        rows.append(np.column_stack([np.full(len(out), f), out[:, 4], xyxy_to_tlwh(out[:, :4])]))
    results = np.concatenate(rows)
    write_results(tmp_path / "res.txt", np.column_stack([results, np.ones(len(results))]))
    assert len(read_results(tmp_path / "res.txt")) == len(results)  # eval's reader takes it


# ------------------------------------------------------------------ the cause, at its source
def test_a_size_velocity_that_would_halve_the_box_in_one_frame_is_dropped():
    mean = np.zeros((2, 8))
    mean[:, 2:4] = [0.5, 10.0]  # aspect, height
    mean[0, 6:8] = [-0.2, -4.0]  # loses 40 %: kept
    mean[1, 6:8] = [-0.3, -6.0]  # would lose 60 %: dropped
    cov = kalman.initiate(mean[:, :4])[1]
    new = kalman.multi_predict(mean, cov)[0]
    np.testing.assert_allclose(new[0, 2:4], [0.3, 6.0])
    np.testing.assert_allclose(new[1, 2:4], [0.5, 10.0])
    np.testing.assert_array_equal(new[1, 6:8], [0.0, 0.0])
    assert mean[1, 7] == -6.0  # the input is not changed


def test_a_coasting_fasttracker_track_keeps_a_positive_box():
    """A box shrinking 4 px a frame for 15 frames, then hidden behind its neighbour: before,
    the occluded track coasted on from 29 px tall through zero and was written 3.4 px upside
    down at frame 25. Now its height stops at 3.49 px, where one more step would halve it."""
    tracker = CropTrack(TrackerConfig.preset("fasttracker").replace(camera_motion="none"))
    heights = []
    for f in range(30):
        occluder = [100.0, 100.0, 160.0, 200.0, 0.95]
        hidden = [110.0, 110.0, 150.0, 195.0 - 4.0 * f, 0.9]
        rows = np.array([occluder] if f >= 15 else [occluder, hidden])
        out = tracker.update(rows)
        _assert_valid(out, len(rows))
        heights.append((out[out[:, 4] == 2, 3] - out[out[:, 4] == 2, 1]).tolist())
    assert all(h == [] for h in heights[25:])  # the occlusion ended: no longer shown
    coasting = [h[0] for h in heights[15:25]]
    np.testing.assert_allclose(coasting[7:], 3.49, atol=0.01)
    assert all(a > b for a, b in zip(coasting[:8], coasting[1:8], strict=False))


def test_a_warp_folding_a_track_beyond_the_horizon_leaves_it_in_place():
    mean, cov = kalman.initiate(np.array([[100.0, 50.0, 0.5, 20.0], [10.0, 10.0, 0.5, 20.0]]))
    h = np.array([[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [-0.02, 0.0, 1.0]])  # w = 1 - x / 50
    moved, moved_cov = kalman.warp(mean, cov, h)
    np.testing.assert_array_equal(moved[0], mean[0])  # w = -1: no image
    np.testing.assert_allclose(moved[1, :2], [10.0 / 0.8, 10.0 / 0.8])  # w = 0.8
    assert np.isfinite(moved).all() and np.isfinite(moved_cov).all()


# ------------------------------------------------------------------ warp
@pytest.mark.parametrize(
    ("warp", "message"),
    [
        (np.full((3, 3), np.nan), "warp= must be finite"),
        (np.zeros((3, 3)), "warp= has h33 = 0"),
        (np.zeros((2, 3)), "warp= scales areas by 0 "),
        (np.diag([1.0, -1.0, 1.0]), "scales areas by -1 "),
        (np.diag([20.0, 20.0, 1.0]), "scales areas by 400 "),
        (np.diag([0.2, 0.2, 1.0]), "scales areas by 0.04 "),
        (np.array([[1.0, 0.0, 1.0], [0.0, 1.0, 0.0], [1.0, 0.0, 1.0]]), "singular"),
        (np.array([[1.0, 0.0, 1e7], [0.0, 1.0, 0.0]]), "shifts by more than"),
        (np.eye(2), r"shape \(2, 2\)"),
        ("identity", "numeric array"),
    ],
)
def test_a_warp_no_camera_makes_is_refused_in_one_line(warp, message):
    tracker = CropTrack()
    tracker.update(np.array([[10.0, 10.0, 50.0, 90.0, 0.9]]))
    with pytest.raises(ConfigError, match=message) as info:
        tracker.update(np.array([[10.0, 10.0, 50.0, 90.0, 0.9]]), warp=warp)
    assert "\n" not in str(info.value)


def test_warps_within_the_bounds_are_taken():
    tracker = CropTrack(TrackerConfig(camera_motion="none", min_hits=1))
    tracker.update(np.array([[10.0, 10.0, 50.0, 90.0, 0.9]]))
    zoom = np.array([[3.0, 0.0, 0.0], [0.0, 3.0, 0.0]])  # area x 9: inside [0.1, 10]
    out = tracker.update(np.array([[30.0, 30.0, 150.0, 270.0, 0.9]]), warp=zoom)
    assert out[:, 4].tolist() == [1.0]  # the zoomed track kept its id
    np.testing.assert_array_equal(tracker.last_warp, np.vstack([zoom, [0, 0, 1]]))


def test_an_impossible_estimate_is_not_applied_and_said_once(monkeypatch, caplog):
    class Singular:
        uses_frames = False

        def estimate(self, frame, dets, tracks):
            return np.zeros((3, 3))

        def reset(self):
            pass

    monkeypatch.setitem(CAMERA_MOTION, "test-singular", lambda frame_rate: Singular())
    tracker = CropTrack(TrackerConfig(camera_motion="test-singular"))
    box = np.array([[10.0, 10.0, 50.0, 90.0, 0.9]])
    with caplog.at_level(logging.WARNING, logger="croptrack.tracker"):
        ids = [tracker.update(box + [f, 0, f, 0, 0])[:, 4].tolist() for f in range(5)]
    assert ids[2:] == [[1.0]] * 3  # the track was not thrown off its object
    assert tracker.last_warp is None
    said = [r.message for r in caplog.records if "impossible warp" in r.message]
    assert len(said) == 1 and "\n" not in said[0]


# ------------------------------------------------------------------ boxes and features
@pytest.mark.parametrize("value", [1e300, -2e6, 1e6 + 1])
def test_a_box_beyond_a_million_pixels_is_refused(value):
    dets = np.array([[10.0, 10.0, 50.0, 90.0, 0.9], [0.0, 0.0, 10.0, 10.0, 0.9]])
    dets[1, 2 if value > 0 else 0] = value
    with pytest.raises(ValueError, match=r"dets row 1 has a coordinate beyond \+-1000000 px"):
        CropTrack().update(dets)
    CropTrack().update(np.array([[-1e6, -1e6, 1e6, 1e6, 0.9]]))  # the bound itself is taken


def test_a_det_file_with_a_box_beyond_a_million_pixels_names_its_line(tmp_path):
    path = tmp_path / "det.txt"
    path.write_text("1,-1,10,20,30,40,0.9,-1,-1,-1\n2,-1,1e300,20,30,40,0.9,-1,-1,-1\n")
    with pytest.raises(InputError, match=r"det.txt:2: x 1e\+300 is beyond \+-1000000 px"):
        read_det(path)
    path.write_text("1,-1,10,20,2e6,40,0.9,-1,-1,-1\n")
    with pytest.raises(InputError, match=r"det.txt:1: width 2e\+06 is above 1000000 px"):
        read_det(path)


@pytest.mark.parametrize(
    ("features", "message"),
    [
        (np.full((2, 4), np.nan), "features row 0 has NaN or inf"),
        (np.array([[1.0, 0, 0, 0], [1e39, 0, 0, 0]]), r"row 1 has a value beyond float32's range"),
        (np.array([["a", "b"], ["c", "d"]]), "features must be real numbers"),
        (np.ones((3, 4)), "one row per detection"),
    ],
)
def test_bad_features_are_refused_in_one_line(features, message):
    dets = np.array([[10.0, 10.0, 50.0, 90.0, 0.9], [100.0, 10.0, 150.0, 90.0, 0.9]])
    with pytest.raises(ValueError, match=message) as info:
        CropTrack().update(dets, features)
    assert "\n" not in str(info.value)


def test_a_features_file_above_float32s_range_names_its_row(tmp_path):
    path = tmp_path / "det.npy"
    feats = np.ones((3, 4))
    feats[2, 1] = 4e38
    np.save(path, feats)
    with pytest.raises(InputError, match=r"feature row 2 \(0-based\) has a value beyond float32"):
        read_features(path, 3)


@pytest.mark.parametrize(
    "image",
    [np.zeros((540, 960, 3), np.uint8), np.zeros((540, 960, 3)), np.zeros((540, 960), np.uint8)],
)
def test_an_image_passed_where_features_go_names_frame(image):
    """BoxMOT's habit, `tracker.update(dets, frame)`."""
    dets = np.array([[10.0, 10.0, 50.0, 90.0, 0.9]])
    with pytest.raises(ValueError, match=r"looks like an image: pass it as frame="):
        CropTrack().update(dets, image)
    CropTrack().update(dets, frame=np.zeros((540, 960, 3), np.uint8))  # as frame= it works


# ------------------------------------------------------------------ bounded work
def test_max_detections_keeps_the_highest_scores_and_their_row_numbers(caplog):
    dets = np.array(
        [
            [0.0, 0.0, 10.0, 10.0, 0.5],
            [100.0, 0.0, 110.0, 10.0, 0.95],
            [200.0, 0.0, 210.0, 10.0, 0.2],
            [300.0, 0.0, 310.0, 10.0, 0.9],
        ]
    )
    capped = CropTrack(TrackerConfig(max_detections=2, camera_motion="none"))
    plain = CropTrack(TrackerConfig(camera_motion="none"))
    with caplog.at_level(logging.WARNING, logger="croptrack.tracker"):
        for step in range(4):
            moved = dets + [step, 0, step, 0, 0]
            out = capped.update(moved)
            expected = plain.update(moved[[1, 3]])  # the two highest scores, in input order
            expected[:, 7] = np.array([1, 3])[expected[:, 7].astype(int)]
            np.testing.assert_array_equal(out, expected)
    assert sorted(out[:, 7].tolist()) == [1.0, 3.0]
    said = [r.message for r in caplog.records if "detections.max_per_frame=2" in r.message]
    assert len(said) == 1  # once a run, not once a frame


def test_rows_below_the_score_floor_are_dropped_by_the_cap_without_a_word(caplog):
    dets = np.array([[0.0, 0.0, 10.0, 10.0, 0.9], [50.0, 0.0, 60.0, 10.0, 0.05]])
    with caplog.at_level(logging.WARNING, logger="croptrack.tracker"):
        out = CropTrack(TrackerConfig(max_detections=1)).update(dets)
    assert out[:, 7].tolist() == [0.0]
    assert not caplog.records  # the dropped row could not have been tracked anyway


def test_the_unmatched_tracks_are_bounded_keeping_the_most_recent(caplog):
    """Two new boxes a frame far from the last ones: with max_detections=3 at most 3 tracks
    wait unmatched, the most recently matched, instead of 2 x the track buffer."""
    tracker = CropTrack(TrackerConfig(max_detections=3, camera_motion="none", min_hits=1))
    with caplog.at_level(logging.WARNING, logger="croptrack.tracker"):
        for f in range(6):
            x = 200.0 * f
            tracker.update(np.array([[x, 0, x + 20, 20, 0.9], [x, 100, x + 20, 120, 0.9]]))
    # After frame 6: its 2 births, and 3 of frame 5's and frame 4's 4 unmatched (frame 5's
    # two, then the first of frame 4's).
    assert tracker.tracks.ids.tolist() == [7, 9, 10, 11, 12]
    assert sum("most recently matched" in r.message for r in caplog.records) == 1


def test_max_detections_is_validated():
    with pytest.raises(ConfigError, match=r"detections.max_per_frame must be in \[1, 10000\]"):
        TrackerConfig(max_detections=0)
    with pytest.raises(ConfigError, match="detections.max_per_frame must be an integer"):
        TrackerConfig(max_detections=2.5)


def test_a_kalman_state_that_is_no_box_is_written_as_the_last_detection(caplog):
    """The last guarantee, behind the filter's own (sizes kept positive): reached here only by
    breaking a track's state by hand."""
    tracker = CropTrack(TrackerConfig(min_hits=1, camera_motion="none"))
    box = [10.0, 20.0, 50.0, 100.0]
    tracker.update(np.array([[*box, 0.9]]))
    written, _ = tracker.motion.written(tracker.tracks)  # the state whose box is written
    written[0, 2] = -0.5  # a negative aspect ratio: x2 < x1
    with caplog.at_level(logging.WARNING, logger="croptrack.tracker"):
        out = tracker._output()
        tracker._output()
    np.testing.assert_array_equal(out[0, :4], box)
    assert sum("came out empty" in r.message for r in caplog.records) == 1


def test_an_embedder_giving_nan_features_is_named_in_one_line():
    class Broken(CropEmbedder):
        dim, crop_size = 4, (8, 8)

        def embed_crops(self, crops):
            out = np.ones((len(crops), 4))
            out[-1, 2] = np.nan
            return out

    frame = np.zeros((60, 80, 3), np.uint8)
    boxes = np.array([[0.0, 0.0, 20.0, 20.0], [30.0, 0.0, 50.0, 20.0]])
    with pytest.raises(ConfigError, match=r"embedder Broken gave NaN or inf features for 1 of 2"):
        Broken().embed(frame, boxes)
