"""The frame loop end to end: rendered sequences -> tracker -> results -> TrackEval."""

import numpy as np
import pytest

from croptrack import CropTrack, TrackerConfig
from croptrack.data.synth import render_sequence
from croptrack.eval import evaluate
from croptrack.io.mot import read_gt, write_results
from croptrack.pipeline import frame_detections, results_rows, track_sequence, track_stream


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
    stream = track_stream(CropTrack(), ((f, d) for f, d, _ in frame_detections(det)))
    out = list(stream)
    assert [r.frame for r in out] == [1, 2, 3, 4, 5]
    rows = results_rows(out)
    assert rows[:, 1].tolist() == [1] * 5  # one object, one id
    np.testing.assert_allclose(rows[:, 2:6], det[:, 2:6])
    assert results_rows([]).shape == (0, 10)
