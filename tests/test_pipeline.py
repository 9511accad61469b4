"""The frame loop end to end: rendered sequences -> tracker -> results -> TrackEval."""

import numpy as np
import pytest

from croptrack import CropTrack, TrackerConfig
from croptrack.data.synth import render_sequence
from croptrack.detectors import YoloDetector, as_detections, checked, load_detector
from croptrack.errors import ConfigError, InputError
from croptrack.eval import evaluate
from croptrack.io.mot import read_gt, write_det, write_results
from croptrack.pipeline import (
    NO_TRACKS,
    embed_detections,
    frame_detections,
    open_source,
    results_rows,
    track_sequence,
    track_source,
    track_stream,
)
from croptrack.sinks import MotSink


@pytest.mark.parametrize("preset", ["cotton", "grapes"])
def test_bytetrack_on_rendered_sequences_scores_in_a_plausible_band(tmp_path, preset):
    seq = render_sequence(preset, tmp_path / "gt", seed=3, n_frames=120, images=False)
    res = track_sequence(seq, TrackerConfig.preset("bytetrack"))
    write_results(tmp_path / "res" / f"{seq.name}.txt", res)
    m = evaluate(tmp_path / "gt", tmp_path / "res")[seq.name]
    # Level-B noise (40 % of boxes jittered) on exact ground truth: a motion tracker should
    # find nearly every object (MOTA high) but lose some localisation and identities.
    assert 55.0 <= m["HOTA"] <= 92.0, m
    assert m["MOTA"] >= 80.0, m
    assert m["IDsw"] >= 0 and m["IDF1"] > 70.0, m
    # Every output frame and id refer to the sequence.
    gt = read_gt(seq / "gt" / "gt.txt")
    assert res[:, 0].min() >= 1 and res[:, 0].max() <= gt[:, 0].max()


def test_frame_detections_yields_every_frame():
    det = np.array([[1, -1, 0, 0, 10, 20, 0.9, -1, -1, -1], [3, -1, 5, 5, 10, 10, 0.5, -1, -1, -1]])
    frames = list(frame_detections(det, n_frames=4))
    assert [f for f, _, _ in frames] == [1, 2, 3, 4]
    assert [len(d) for _, d, _ in frames] == [1, 0, 1, 0]
    np.testing.assert_array_equal(frames[0][1][0], [0, 0, 10, 20, 0.9, 0])
    assert frames[2][2].tolist() == [1]


def test_streaming_matches_batch_rows():
    det = np.array([[f, -1, 10 + 3 * f, 10, 40, 40, 0.9, -1, -1, -1] for f in range(1, 6)])
    tracker = CropTrack(TrackerConfig(output_box="detection"))  # rows = the detections' boxes
    stream = track_stream(tracker, ((f, d) for f, d, _ in frame_detections(det)))
    out = list(stream)
    assert [r.frame for r in out] == [1, 2, 3, 4, 5]
    rows = results_rows(out)
    assert rows[:, 1].tolist() == [1] * 5  # one object, one id
    np.testing.assert_allclose(rows[:, 2:6], det[:, 2:6])
    assert results_rows([]).shape == (0, 10)


def test_track_stream_runs_a_detector_on_each_frame():
    frames = [(f, np.full((60, 80, 3), f, np.uint8)) for f in range(1, 4)]
    seen: list[int] = []

    def detector(image):
        seen.append(int(image[0, 0, 0]))
        return np.array([[10, 10, 30, 40, 0.9, 0]])

    out = list(track_stream(CropTrack(), detector, frames))
    assert seen == [1, 2, 3] and [r.frame for r in out] == [1, 2, 3]
    assert out[0].image is frames[0][1]
    assert results_rows(out)[:, 1].tolist() == [1, 1, 1]
    with pytest.raises(ValueError, match="needs frames"):
        next(track_stream(CropTrack(), detector))


def test_each_result_holds_the_detections_its_frame_was_tracked_on():
    # held back a few frames or not, each frame's result comes with the boxes update was given
    # for that frame (the tracks' det_index name them): frame f's detector gives f boxes
    frames = [(f, np.full((60, 200, 3), f, np.uint8)) for f in range(1, 9)]

    def detector(image):
        n = int(image[0, 0, 0])
        return np.array([[10 + 20 * k, 10, 25 + 20 * k, 40, 0.9, 0] for k in range(n)])

    for held in (True, False):
        out = list(track_stream(CropTrack(), detector, frames, hold_back=held))
        assert [r.frame for r in out] == list(range(1, 9))
        assert [len(r.detections) for r in out] == list(range(1, 9))
        for r in out:
            np.testing.assert_array_equal(r.detections, detector(r.image))
            matched = r.tracks[r.tracks[:, 7] >= 0]
            named = r.detections[matched[:, 7].astype(int)]
            # each names its own box of its frame (the boxes are 20 px apart)
            assert len(matched) and (np.abs(matched[:, 0] - named[:, 0]) < 5).all()


def test_track_stream_stops_when_frames_run_out():
    det = np.array([[f, -1, 10, 10, 40, 40, 0.9, -1, -1, -1] for f in range(1, 6)])
    frames = [(f, np.zeros((60, 80, 3), np.uint8)) for f in (1, 2, 3)]
    stream = track_stream(CropTrack(), ((f, d) for f, d, _ in frame_detections(det)), frames)
    assert [r.frame for r in stream] == [1, 2, 3]


class _Recording:
    """Any tracker of the protocol: update(dets, features, frame) -> (M, 8), reset()."""

    def __init__(self):
        self.calls = []

    def update(self, dets, features=None, frame=None):
        self.calls.append((len(dets), features, None if frame is None else int(frame[0, 0, 0])))
        return NO_TRACKS

    def reset(self):
        self.calls.append("reset")


def test_track_stream_drives_any_tracker_of_the_protocol():
    det = np.array([[f, -1, 10, 10, 40, 40, 0.9, -1, -1, -1] for f in (1, 1, 3)])
    frames = [(f, np.full((60, 80, 3), f, np.uint8)) for f in (1, 2, 3)]
    feats = [np.ones((2, 4)), np.ones((0, 4)), np.zeros((1, 4))]
    tracker = _Recording()
    dets = ((f, d) for f, d, _ in frame_detections(det))
    out = list(track_stream(tracker, dets, frames, feats))
    assert [r.frame for r in out] == [1, 2, 3] and all(r.tracks.shape == (0, 8) for r in out)
    assert tracker.calls[0] == "reset"  # a stream is one video
    assert [(n, f.shape, image) for n, f, image in tracker.calls[1:]] == [
        (2, (2, 4), 1),
        (0, (0, 4), 2),
        (1, (1, 4), 3),
    ]
    assert results_rows(out).shape == (0, 10)


class _RowEmbedder:
    """Embeds a box as (frame's pixel value, x1): shows which frame and box each row came from."""

    def embed(self, frame, boxes):
        return np.column_stack([np.full(len(boxes), frame[0, 0, 0]), boxes[:, 0]])


def test_embed_detections_pairs_frames_with_det_rows():
    det = np.array(
        [[f, -1, x, 10, 20, 20, 0.9, -1, -1, -1] for f, x in ((2, 5), (1, 7), (2, 9), (4, 3))]
    )
    frames = [(f, np.full((60, 80, 3), 10 * f, np.uint8)) for f in (1, 2, 3)]
    out = embed_detections(_RowEmbedder(), det, frames, n_frames=4)
    # Row i belongs to det row i; frame 4 has no image, so its row stays zero.
    np.testing.assert_array_equal(out, [[20, 5], [10, 7], [20, 9], [0, 0]])
    assert embed_detections(_RowEmbedder(), det[:0], frames).shape == (0, 0)


def test_open_source_blank_frames_fit_the_boxes(tmp_path):
    det = np.array(
        [[1, -1, 600, 300, 100, 120, 0.9, -1, -1, -1], [4, -1, 0, 0, 9, 9, 0.9, -1, -1, -1]]
    )
    write_det(tmp_path / "seq" / "det" / "det.txt", det)
    src = open_source(tmp_path / "seq", images=False)
    assert (src.frames.width, src.frames.height, src.n_frames) == (1280, 720, 4)
    assert src.fps == 30.0 and src.name == "seq" and not src.images
    src = open_source(tmp_path / "seq", images=False, width=700, height=500, fps=12)
    assert (src.frames.width, src.frames.height, src.fps) == (700, 500, 12.0)
    with pytest.raises(InputError, match="use --no-images"):
        open_source(tmp_path / "seq")
    with pytest.raises(InputError, match="no detections"):
        open_source(tmp_path)


def test_track_source_feeds_sinks(tmp_path):
    seq = render_sequence("grapes", tmp_path, seed=1, n_frames=15, images=False)
    src = open_source(seq, images=False)
    sink = MotSink(tmp_path / "res.txt")
    stats = track_source(src, CropTrack(TrackerConfig.preset("bytetrack")), [sink])
    assert stats.frames == 15
    np.testing.assert_array_equal(
        sink.rows, track_sequence(seq, TrackerConfig.preset("bytetrack"))
    )  # one loop: the same rows as the batch path


class _FakeBoxes:
    def __init__(self, xyxy, conf, cls):
        self.xyxy, self.conf, self.cls = np.array(xyxy), np.array(conf), np.array(cls)


class _FakeYolo:
    """Stands in for ultralytics.YOLO: called with a frame, returns a list of results."""

    def __init__(self, boxes):
        self.boxes, self.calls = boxes, []

    def __call__(self, frame, conf, verbose):
        self.calls.append((frame.shape, conf, verbose))
        return [type("Result", (), {"boxes": self.boxes})()]


def test_yolo_adapter_plumbing():
    model = _FakeYolo(_FakeBoxes([[1, 2, 3, 4], [5, 6, 7, 8]], [0.9, 0.4], [0, 2]))
    dets = checked(YoloDetector(model, conf=0.2))(np.zeros((30, 40, 3), np.uint8))
    np.testing.assert_array_equal(dets, [[1, 2, 3, 4, 0.9, 0], [5, 6, 7, 8, 0.4, 2]])
    assert model.calls == [((30, 40, 3), 0.2, False)]
    empty = YoloDetector(_FakeYolo(_FakeBoxes(np.empty((0, 4)), [], [])))
    assert empty(np.zeros((30, 40, 3), np.uint8)).shape == (0, 6)


def test_yolo_model_from_a_yaml_config():
    ultralytics = pytest.importorskip("ultralytics")
    detector = YoloDetector(ultralytics.YOLO("yolov8n.yaml"))  # random weights, no download
    assert as_detections(detector(np.zeros((64, 64, 3), np.uint8))).shape[1] == 6


def test_detector_output_checks():
    assert as_detections(np.array([[0, 0, 5, 5, 0.5]])).tolist() == [[0, 0, 5, 5, 0.5, 0]]
    assert as_detections([]).shape == (0, 6)
    with pytest.raises(ConfigError, match=r"must return \(N, 6\)"):
        as_detections(np.zeros((2, 3)), "mod:fn")
    with pytest.raises(ConfigError, match="NaN"):
        as_detections([[0, 0, 5, 5, np.nan, 0]])
    with pytest.raises(ConfigError, match="expected module:callable"):
        load_detector("just_a_name")
    with pytest.raises(ConfigError, match="no callable 'nope'"):
        load_detector("croptrack.pipeline:nope")
