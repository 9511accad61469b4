"""Short gaps (croptrack.gaps): drawn across in a run that writes files, coasted over in a live
loop, and only while the video's detector is seen to miss boxes one frame at a time. Scenes
scripted and checked by hand."""

import numpy as np
import pytest

from croptrack import CropTrack, TrackerConfig
from croptrack.backfill import Backfill
from croptrack.gaps import PRIOR_ROWS, GapFill, MissRate
from croptrack.loop import frame_detections
from croptrack.pipeline import track_stream


def row(track_id, x=0.0, score=0.9, det=0):
    """One (1, 8) output row of `track_id`, a 10 px box at (x, 0)."""
    return np.array([[x, 0.0, x + 10.0, 10.0, track_id, score, 0.0, det]], float)


NONE = np.empty((0, 8))


def missing(rate: float) -> GapFill:
    """A 3-frame filler that has read 1000 rows, `rate` of them one frame after a miss."""
    fill = GapFill(max_frames=3, min_rate=0.05)
    fill.rate.add(1000, int(round(rate * 1000)))
    return fill


# ---------------------------------------------------------------- the miss rate
@pytest.mark.parametrize(
    ("rows", "single", "high"),
    # 5 % of the rows and of PRIOR_ROWS (200) more: (rows + 200) / 20 one-frame gaps
    [(100, 15, True), (100, 14, False), (1000, 60, True), (1000, 59, False), (0, 0, False)],
)
def test_short_gaps_are_misses_from_5_percent_of_the_rows_and_200_more(rows, single, high):
    assert PRIOR_ROWS == 200
    rate = MissRate(0.05)
    rate.add(rows, single)
    assert rate.high is high


# ---------------------------------------------------------------- GapFill
def test_a_two_frame_gap_is_drawn_on_the_line_between_its_rows():
    fill = missing(0.2)
    assert fill.fills(1, row(7, x=0.0, score=0.8, det=3)) == []
    assert fill.fills(2, row(9)) == []  # another id: 7 missed at 2 and 3
    assert fill.fills(3, row(9)) == []
    out = fill.fills(4, row(7, x=30.0, score=0.6, det=5))
    assert [f for f, _ in out] == [2, 3]
    (a,), (b,) = out[0][1], out[1][1]
    assert a.tolist() == [10.0, 0.0, 20.0, 10.0, 7.0, 0.6, 0.0, -1.0]  # a third of the way
    assert b.tolist() == [20.0, 0.0, 30.0, 10.0, 7.0, 0.6, 0.0, -1.0]  # two thirds


def test_a_gap_longer_than_max_frames_is_left_and_the_rate_counts_one_frame_gaps():
    fill = missing(0.2)
    fill.fills(1, row(1))
    assert fill.fills(6, row(1, x=50.0)) == []  # 4 frames missed, at most 3 filled
    rows_before, single_before = fill.rate.rows, fill.rate.single
    fill.fills(8, row(1, x=60.0))  # one frame missed: counted
    assert (fill.rate.rows, fill.rate.single) == (rows_before + 1, single_before + 1)


def test_nothing_is_drawn_while_gaps_are_few():
    fill = missing(0.04)  # a detector that misses little: a gap is an object hidden or gone
    fill.fills(1, row(1))
    assert fill.fills(3, row(1, x=20.0)) == []


def test_the_filler_forgets_ids_gone_longer_than_it_fills():
    fill = missing(0.2)
    for f in range(1, 200):  # a new id every frame, each seen once
        fill.fills(f, row(f))
    assert len(fill._last) <= 4 + 64 + 4  # bounded by the recent ids, not the 199 seen


def test_backfill_keeps_a_filled_row_when_its_id_is_confirmed_and_drops_it_otherwise():
    fill = missing(0.2)
    held = Backfill(window=3, fill=fill)
    out = list(held.push(1, None, row(1), row(2)))  # 1 confirmed, 2 not (yet)
    out += list(held.push(2, None, NONE, NONE))  # both missed
    out += list(held.push(3, None, row(1, x=20.0), row(2, x=20.0)))  # 2 never confirmed
    out += list(held.push(4, None, row(1, x=30.0), NONE))
    out += list(held.flush())
    ids = {f: t[:, 4].tolist() for f, _, t in out}
    assert ids == {1: [1.0], 2: [1.0], 3: [1.0], 4: [1.0]}
    assert out[1][2][0, :4].tolist() == [10.0, 0.0, 20.0, 10.0]


def test_a_fill_longer_than_the_window_is_refused():
    with pytest.raises(ValueError, match="needs a window that long"):
        Backfill(window=2, fill=GapFill(max_frames=3, min_rate=0.05))


# ---------------------------------------------------------------- through the tracker
def scene(misses_every: int, frames: int = 40, n: int = 8) -> list[np.ndarray]:
    """`n` still 40 px objects 100 px apart; object k is missed at frames where
    (frame + k) % misses_every == 0 (one frame at a time), none missed with 0."""
    out = []
    for f in range(1, frames + 1):
        keep = [k for k in range(n) if not misses_every or (f + k) % misses_every != 0 or f < 4]
        boxes = [[100.0 * k, 50.0, 100.0 * k + 40.0, 90.0, 0.9, 0.0] for k in keep]
        out.append(np.array(boxes, float).reshape(-1, 6))
    return out


def cfg(**changes):
    base = {"camera_motion": "none", "appearance_metric": "none", "motion_reid.gate": 0}
    return TrackerConfig(**{**base, **changes})


def per_frame(tracker, frames, hold_back):
    stream = track_stream(tracker, enumerate(frames, start=1), hold_back=hold_back)
    return {r.frame: r.tracks for r in stream}


def test_a_noisy_detectors_misses_are_filled_in_the_files_and_coasted_live():
    frames = scene(misses_every=5)  # each object missed 1 frame in 5: 20 % of its rows
    for hold_back in (True, False):
        out = per_frame(CropTrack(cfg()), frames, hold_back)
        # 8 objects, 8 ids; once 20 % of the rows say so (after about 100 rows, frame 16)
        # every frame shows all 8, the missed one on its still box
        assert {int(i) for t in out.values() for i in t[:, 4]} == set(range(1, 9))
        assert all(len(out[f]) == 8 for f in range(17, 40)), hold_back  # 40: no after
        k = next(k for k in range(8) if (30 + k) % 5 == 0)  # the object missed at frame 30
        (box,) = out[30][out[30][:, 4] == k + 1, :4]
        assert np.allclose(box, [100.0 * k, 50.0, 100.0 * k + 40.0, 90.0], atol=0.5)
        assert out[30][out[30][:, 4] == k + 1, 7] == -1  # no detection behind it


def test_without_gaps_or_under_a_detector_that_seldom_misses_a_gap_stays_a_gap():
    noisy, clean = scene(misses_every=5), scene(misses_every=25)  # 20 % and 4 % of the rows
    for frames, changes in ((noisy, {"gaps.max_frames": 0}), (clean, {})):
        for hold_back in (True, False):
            out = per_frame(CropTrack(cfg(**changes)), frames, hold_back)
            shown = sum(len(t) for f, t in out.items() if f >= 4)
            assert shown == sum(len(d) for d in frames[3:])  # a row per detection, no more


def test_the_paper_presets_have_no_gaps_and_the_default_fills_three_frames_coasts_one():
    assert TrackerConfig.preset("croptrack").gaps is None
    gaps = TrackerConfig().gaps
    assert (gaps.max_frames, gaps.min_miss_rate, gaps.live_frames) == (3, 0.05, 1)
    # the files hold back long enough to fill, whatever the confirmation window
    tracker = CropTrack(TrackerConfig(frame_rate=5, **{"lifecycle.backfill": False}))
    assert tracker.hold_back(True) == 3 and tracker.hold_back(False) == 0


def test_the_result_sink_says_which_rows_no_detection_is_behind(tmp_path):
    from croptrack.counting.stitch import drawn_rows
    from croptrack.sinks import MotSink

    sink = MotSink(tmp_path / "a.txt")
    sink.add(1, None, np.concatenate([row(1, det=0), row(2, det=-1)]))
    sink.add(2, None, row(1, det=-1))
    assert drawn_rows(sink.det_index).tolist() == [False, True, True]
    blind = MotSink(tmp_path / "b.txt")  # a tracker that never says which detection
    blind.add(1, None, row(1, det=-1))
    assert drawn_rows(blind.det_index) is None


def test_track_and_compare_write_the_same_drawn_and_smoothed_tracks_and_count(tmp_path):
    # a noisy detector (level A: a fifth of the boxes dropped at random) on rendered cotton:
    # `croptrack track` and `experiment compare`'s runner give the same files, drawn rows and
    # smoothed boxes included
    from typer.testing import CliRunner

    from croptrack.cli import app
    from croptrack.data.perturb import perturb_sequence
    from croptrack.data.synth import render_sequence
    from croptrack.experiments.sequences import run_sequence
    from croptrack.io.mot import read_det, read_results, read_seqinfo

    seq = render_sequence("cotton", tmp_path / "data", seed=3, n_frames=60, images=False)
    perturb_sequence(seq, "A", seed=1)
    out = tmp_path / "track"
    result = CliRunner().invoke(app, ["track", str(seq), "--no-images", "--out", str(out)])
    assert result.exit_code == 0, result.output
    run_sequence(seq, ["default"], "none", tmp_path / "c", tmp_path / "res", staged=["default"])
    name = f"{seq.name}.txt"
    tracks = read_results(out / name)
    assert np.array_equal(tracks, read_results(tmp_path / "res" / "default" / name))
    counted = read_results(out / f"{seq.name}.counted.txt")
    assert np.array_equal(counted, read_results(tmp_path / "res" / "default.counted" / name))
    off = {"gaps.max_frames": 0, "smoothing.lag": 0}
    plain = CropTrack(TrackerConfig(frame_rate=read_seqinfo(seq).frame_rate, **off))
    rows = track_stream(
        plain, ((f, d) for f, d, _ in frame_detections(read_det(seq / "det/det.txt"), 60))
    )
    assert len(tracks) > sum(len(r.tracks) for r in rows)  # gaps drawn across
