"""Fixed-lag smoothing (croptrack.smoothing): one Rauch-Tung-Striebel step checked by hand, and
a jittered box pulled back to where the frames around it put it in a run that writes files."""

import numpy as np
import pytest

from croptrack import CropTrack, TrackerConfig
from croptrack.backfill import Backfill
from croptrack.pipeline import track_stream
from croptrack.smoothing import Smoother, _back


def block(p, pv, v):
    """(1, 3, 4) covariance blocks, the same 2 x 2 [[p, pv], [pv, v]] for x, y, a, h."""
    return np.array([[[p] * 4, [pv] * 4, [v] * 4]], float)


def test_one_step_back_without_process_noise_follows_the_next_state_exactly():
    # P = I, F = [[1, 1], [0, 1]], Q = 0: P_next = F P F^T = [[2, 1], [1, 1]] and
    # C = P F^T P_next^-1 = [[1, -1], [0, 1]]. Filtered (x 0, v 1), predicted next (1, 1),
    # smoothed next (3, 1): x = 0 + 1 * 2 - 1 * 0 = 2, v = 1 + 0 = 1 (x_next = x + v, exactly).
    mean = np.array([[0.0, 0, 0, 10, 1, 0, 0, 0]])
    prior = np.array([[1.0, 0, 0, 10, 1, 0, 0, 0]])
    after = np.array([[3.0, 0, 0, 10, 1, 0, 0, 0]])
    out = _back(mean, block(1, 0, 1), prior, block(2, 1, 1), after)
    assert out[0].tolist() == pytest.approx([2.0, 0, 0, 10, 1, 0, 0, 0])


def test_one_step_back_with_a_certain_state_moves_nothing():
    # P = 0 (the filter is sure of this frame): C = 0, whatever comes next
    mean = np.array([[5.0, 6, 0.5, 40, 1, 0, 0, 0]])
    out = _back(mean, block(0, 0, 0), mean + 1, block(1, 0, 1), mean + 9)
    assert out.tolist() == mean.tolist()


def cfg(**changes):
    base = {"camera_motion": "none", "appearance_metric": "none", "motion_reid.gate": 0}
    return TrackerConfig(**{**base, **changes})


def scene(jitter: float) -> list[np.ndarray]:
    """One still 40 px object at x 100 for 30 frames; frame 15's box `jitter` px to the right,
    scored 0.5 (the others 0.95)."""
    out = []
    for f in range(1, 31):
        x = 100.0 + (jitter if f == 15 else 0.0)
        out.append(np.array([[x, 50.0, x + 40.0, 90.0, 0.5 if f == 15 else 0.95, 0.0]]))
    return out


def x_at(tracker, frames, hold_back, frame):
    for r in track_stream(tracker, enumerate(frames, start=1), hold_back=hold_back):
        if r.frame == frame:
            return float(r.tracks[0, 0])
    raise AssertionError(frame)


def test_a_jittered_box_is_drawn_nearer_the_frames_around_it_and_a_clean_one_stays():
    filtered = x_at(CropTrack(cfg(**{"smoothing.lag": 0})), scene(10.0), True, 15)
    smoothed = x_at(CropTrack(cfg()), scene(10.0), True, 15)
    # the filter took 7.1 px of the 10 px jump (part as a velocity); the next 3 clean frames
    # take 1.9 px of it back (to 105.1): a constant-velocity model's view of one odd box
    assert 100.0 < smoothed < filtered - 1.5 < 110.0
    live = x_at(CropTrack(cfg()), scene(10.0), False, 15)
    assert live == pytest.approx(filtered)  # a live loop smooths nothing
    clean = x_at(CropTrack(cfg()), scene(0.0), True, 15)
    assert clean == pytest.approx(100.0, abs=1e-6)


def test_the_paper_presets_do_not_smooth_and_the_default_looks_three_frames_ahead():
    assert TrackerConfig.preset("croptrack").smoothing is None
    assert TrackerConfig().smoothing.lag == 3
    assert CropTrack(TrackerConfig(**{"motion.output_box": "detection"})).smoother() is None
    assert TrackerConfig(**{"motion.output_box": "detection"}).unread(["smoothing.lag"])
    with pytest.raises(ValueError, match="a lag of 4 frames needs a window that long"):
        Backfill(window=3, smoother=Smoother(4))
