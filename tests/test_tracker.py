"""CropTrack.update(): behaviour on scripted scenes and on random streams, for every preset."""

import logging

import numpy as np
import pytest

from croptrack import PRESETS, CropTrack, TrackerConfig

# A live loop confirms at the 2nd match, as ByteTrack does (the default: at the 1st while few
# births die short), for the tests of what happens to a new track before it is confirmed.
BYTETRACK_LIVE = {"lifecycle.live_min_hits": 2}


def box(x, y, s=50.0):
    return [x, y, x + s, y + s]


def crossing_scene(seed=0):
    """Two look-alike objects approach; a leaf hides both for 8 frames while the camera stops, so
    they reappear short of where constant velocity puts them: each nearer the other's prediction.
    Ten static look-alikes stand elsewhere. Yields (dets, feats, true ids) per frame."""
    rng = np.random.default_rng(seed)
    base = 3.0 * rng.normal(size=64)  # shared look: cosine ~0.9 between different objects
    signature = rng.normal(size=(12, 64))
    for f in range(1, 41):
        xa, xb = (100 + 4 * (f - 1), 220 - 4 * (f - 1)) if f <= 12 else (155, 165)
        boxes, ids = [], []
        if not 13 <= f <= 20:
            boxes += [box(xa, 200), box(xb, 200)]
            ids += [0, 1]
        for k in range(10):
            boxes.append(box(400 + 80 * (k % 5), 50 + 300 * (k // 5)))
            ids.append(2 + k)
        ids = np.array(ids)
        feats = base + signature[ids] + 0.3 * rng.normal(size=(len(ids), 64))
        dets = np.column_stack([np.array(boxes), np.full(len(ids), 0.9)])
        yield dets, feats, ids


def ids_given_to(preset, scene, use_features=True):
    """{true object: set of track ids it was output with} over the whole scene."""
    tracker = CropTrack(TrackerConfig.preset(preset))
    given: dict[int, set[int]] = {}
    for dets, feats, truth in scene:
        out = tracker.update(dets, feats if use_features else None)
        for row in out:
            given.setdefault(int(truth[int(row[7])]), set()).add(int(row[4]))
    return given


def test_bytetrack_swaps_where_croptrack_keeps_identities():
    byte = ids_given_to("bytetrack", crossing_scene())
    crop = ids_given_to("croptrack", crossing_scene())
    # ByteTrack follows motion: after the gap each object takes the other's id.
    assert byte[0] == byte[1] == {1, 2}
    # CropTrack's candidates include both pairs; appearance resolves the conflict.
    assert crop[0] == {1} and crop[1] == {2}
    # The static neighbours keep one id each under both.
    assert all(len(crop[k]) == 1 and len(byte[k]) == 1 for k in range(2, 12))
    # Without features CropTrack is a motion tracker and swaps like ByteTrack.
    motion_only = ids_given_to("croptrack", crossing_scene(), use_features=False)
    assert motion_only[0] == {1, 2}


def random_stream(n_frames=300, seed=0, dim=32):
    rng = np.random.default_rng(seed)
    for _ in range(n_frames):
        n = int(rng.integers(0, 30))
        xy = rng.uniform(0, 1800, size=(n, 2))
        wh = rng.uniform(5, 200, size=(n, 2))
        dets = np.column_stack([xy, xy + wh, rng.uniform(0, 1, n), rng.integers(0, 3, n)])
        yield dets, rng.normal(size=(n, dim))


@pytest.mark.parametrize("preset", PRESETS)
@pytest.mark.parametrize("with_features", [True, False])
def test_every_preset_survives_random_boxes(preset, with_features):
    config = TrackerConfig.preset(preset)
    tracker = CropTrack(config)
    n_out = 0
    for dets, feats in random_stream():
        out = tracker.update(dets, feats if with_features else None)
        assert out.shape[1] == 8 and np.isfinite(out).all()
        assert len(np.unique(out[:, 4])) == len(out)  # ids unique per frame
        rows = out[:, 7].astype(int)
        matched = rows >= 0  # Kalman-box presets also show tracks coasting unmatched (-1)
        assert (rows < len(dets)).all() and (matched.all() or config.output_box == "kalman")
        rows = rows[matched]
        assert len(np.unique(rows)) == len(rows)  # a detection updates at most one track
        np.testing.assert_array_equal(out[matched, 6], dets[rows, 5])
        if config.output_box == "detection":  # the others write the Kalman box
            np.testing.assert_array_equal(out[:, :4], dets[rows, :4])
        n_out += len(out)
    assert n_out > 0


def moving_objects(n_frames=120, n_obj=12, seed=0, miss=0.2):
    """60 px objects 80 px apart drifting with a swaying camera, jittered; some missed."""
    rng = np.random.default_rng(seed)
    start = np.stack(np.meshgrid(np.arange(4) * 80.0, np.arange(3) * 80.0), -1).reshape(-1, 2)
    for f in range(n_frames):
        pos = start[:n_obj] + [3.0 * f + 40 * np.sin(f / 15), 0.0] + rng.normal(0, 5, (n_obj, 2))
        keep = rng.uniform(size=n_obj) > miss
        ids = np.flatnonzero(keep)
        dets = np.column_stack([pos[ids], pos[ids] + 60, rng.uniform(0.5, 1.0, len(ids))])
        yield dets, rng.normal(size=(len(ids), 128)), ids


def id_switches(preset, use_features=True, **changes):
    tracker = CropTrack(TrackerConfig.preset(preset).replace(**changes))
    last: dict[int, int] = {}
    switches = 0
    for dets, feats, truth in moving_objects():
        for row in tracker.update(dets, feats if use_features else None):
            obj = int(truth[int(row[7])])
            switches += obj in last and last[obj] != int(row[4])
            last[obj] = int(row[4])
    return switches


def test_random_features_never_make_croptrack_worse_than_motion():
    # Unrelated features fail the appearance gate: CropTrack keeps its motion decisions.
    guarded = id_switches("croptrack")
    assert guarded <= id_switches("bytetrack")
    assert guarded == id_switches("croptrack", use_features=False)
    # Either guard alone holds here; without both the same features churn identities (82).
    assert id_switches("croptrack", appearance_gate=2.0) == guarded
    assert id_switches("croptrack", second_gate="none") == guarded
    assert id_switches("croptrack", appearance_gate=2.0, second_gate="none") > guarded + 20


def test_empty_frames_and_a_track_coming_back():
    tracker = CropTrack()
    first = tracker.update(np.array([box(10, 10) + [0.9]]))
    assert first[:, 4].tolist() == [1]  # born in frame 1: confirmed at once
    for _ in range(5):
        assert tracker.update(np.empty((0, 5))).shape == (0, 8)
    back = tracker.update(np.array([box(10, 10) + [0.9]]))
    assert back[:, 4].tolist() == [1]


def test_track_buffer_scales_with_frame_rate():
    def gap_then_return(frame_rate, gap):
        tracker = CropTrack(TrackerConfig(frame_rate=frame_rate, track_buffer=30))
        tracker.update(np.array([box(10, 10) + [0.9]]))
        for _ in range(gap):
            tracker.update(np.empty((0, 5)))
        return tracker.update(np.array([box(10, 10) + [0.9]]))

    assert gap_then_return(30, 29)[:, 4].tolist() == [1]  # lost 30 frames: kept
    assert gap_then_return(30, 31)[:, 4].tolist() == [2]  # lost 32: removed; a new id (live:
    assert gap_then_return(10, 9)[:, 4].tolist() == [1]  # shown from its birth)
    assert gap_then_return(10, 11)[:, 4].tolist() == [2]


def test_a_live_loop_shows_a_track_from_its_birth_a_held_one_confirms_at_the_third():
    one = np.array([box(10, 10) + [0.9]])
    both = np.array([box(10, 10) + [0.9], box(500, 500) + [0.9]])
    live = CropTrack()  # update() alone: lifecycle.live_min_hits, 1
    live.update(one)
    assert live.update(both)[:, 4].tolist() == [1, 2]  # the newcomer of frame 2 at its birth
    assert len(live.tentative) == 0
    byte = CropTrack(TrackerConfig().replace(**BYTETRACK_LIVE))
    byte.update(one)
    assert byte.update(both)[:, 4].tolist() == [1]  # not output yet,
    assert byte.tentative[:, 4].tolist() == [2]  # only offered
    assert sorted(byte.update(both)[:, 4].tolist()) == [1, 2]  # its second match
    held = CropTrack()
    # held back by a loop that writes files: min_hits 3, each frame (3 - 1) * (2 + 1) = 6 late
    assert held.hold_back(True) == 6
    held.update(one)
    assert held.update(both)[:, 4].tolist() == [1]
    assert held.tentative[:, 4].tolist() == [2]  # offered for backfill
    assert held.update(both)[:, 4].tolist() == [1]  # its second match
    assert sorted(held.update(both)[:, 4].tolist()) == [1, 2]  # its third
    assert len(held.tentative) == 0
    assert held.hold_back(False) == 0 and held.life.min_hits == 1  # live again
    held.hold_back(True)
    held.reset()  # a new video, in the user's own loop: live until a loop holds back again
    assert held.life.min_hits == 1 and held.life.adapts


def _live_run(rows_of_frame, frames):
    """A live loop over `frames` frames of object 1 at (10, 10) plus `rows_of_frame(f)`; per
    frame, the ids shown."""
    live = CropTrack(TrackerConfig(camera_motion="none"))
    shown = []
    for f in range(1, frames + 1):
        rows = [box(10, 10) + [0.9]] + rows_of_frame(f)
        shown.append(sorted(live.update(np.array(rows))[:, 4].tolist()))
    return live, shown


def _spot(i):
    """The i-th of a grid of places 200 px apart, away from object 1 and the newcomer."""
    return box(100 + 200 * (i % 8), 700 + 200 * (i // 8))


def test_a_live_loop_confirms_later_where_more_births_die_short():
    newcomer = box(500, 300) + [0.9]
    # clean: no birth dies; the newcomer of frame 40 is shown at its birth
    live, shown = _live_run(lambda f: [newcomer] if f >= 40 else [], 40)
    assert shown[-1] == [1, 2] and live.life.births_seen.tolist() == [0, 1]

    # a third die: in each 3 frames from frame 2 to 37, two boxes seen twice each and one seen
    # once, each at its own place (a birth dies when unmatched past the 2 frames a new track
    # waits at 30 fps): 12 of 37 births died, a share above 0.25 (`live_short_births`) and
    # not above 0.4, so the newcomer of frame 40 is shown from its 2nd match
    def a_third(f):
        k, j = divmod(f - 2, 3)
        rows = [_spot(3 * k) + [0.9]] if j in (0, 1) else []
        rows += [_spot(3 * k + 1) + [0.9]] if j in (1, 2) else []
        rows += [_spot(3 * k + 2) + [0.9]] if j == 2 else []
        return (rows if 2 <= f <= 37 else []) + ([newcomer] if f >= 40 else [])

    live, shown = _live_run(a_third, 41)
    assert live.life.min_hits == 2
    newcomer_id = max(shown[-1])
    assert [newcomer_id in s for s in shown[-2:]] == [False, True]
    assert live.life.births_seen.tolist() == [12, 26]

    # noisy: a one-frame false box in each of frames 1-38, each at its own place. By frame 22,
    # 19 died (frames 1-19) of 20 births (object 1 matched again): above 0.4 of them, so a live
    # loop waits for the 3rd match, and the newcomer of frame 40 is shown at frame 42
    def noisy(f):
        return ([_spot(f) + [0.9]] if f < 39 else []) + ([newcomer] if f >= 40 else [])

    live, shown = _live_run(noisy, 42)
    newcomer_id = max(shown[-1])
    assert [newcomer_id in s for s in shown[-3:]] == [False, False, True]
    assert live.life.min_hits == 3 and live.life.births_seen.tolist() == [38, 2]
    live.reset()  # a new video: its births not seen yet
    assert live.life.min_hits == 1 and live.life.births_seen.tolist() == [0, 0]


def test_a_live_loop_waits_to_show_a_birth_on_a_track_it_just_missed():
    # Track 1 stands at x 100-150 for five frames; in frame 6 its box is gone and one at x
    # 145-195 overlaps its prediction by 5 x 50 px (IoU 250 / 4750 = 0.05, under every gate):
    # perhaps its own object. It starts track 2, shown from its second match, not at its birth
    # (an id for a frame, had it been track 1's object); track 3, on no track, at its birth.
    live = CropTrack(TrackerConfig(camera_motion="none"))
    for _ in range(5):
        live.update(np.array([box(100, 100) + [0.9]]))
    both = np.array([box(145, 100) + [0.9], box(600, 600) + [0.9]])
    assert live.update(both)[:, 4].tolist() == [3]
    assert sorted(live.update(both)[:, 4].tolist()) == [2, 3]


def test_a_live_loop_waits_to_show_a_birth_the_camera_takes_out_of_view():
    # Frame 1's boxes reach x 0-1000. In frame 2 the camera moves the view 10 px (its content 10
    # px left): a box born at the left edge (x 0-50) is leaving the view, one at the right edge
    # (x 950-1000) coming in, one in the middle neither. The one leaving waits for its second
    # match; the others are shown at their birth.
    live = CropTrack(TrackerConfig(camera_motion="none"))
    live.update(np.array([box(0, 100) + [0.9], box(950, 100) + [0.9]]))
    left = np.array([[1.0, 0.0, -10.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]])
    frame2 = [[0.0, 100.0, 40.0, 150.0, 0.9], box(940, 100) + [0.9]]
    frame2 += [box(0, 500) + [0.9], box(950, 500) + [0.9], box(500, 500) + [0.9]]
    out = live.update(np.array(frame2), warp=left)
    assert sorted(out[:, 4].tolist()) == [1, 2, 4, 5]  # 3, at the left edge, not yet
    frame3 = [[0.0, 100.0, 30.0, 150.0, 0.9], box(930, 100) + [0.9]]
    frame3 += [[0.0, 500.0, 40.0, 550.0, 0.9], box(940, 500) + [0.9], box(490, 500) + [0.9]]
    assert sorted(live.update(np.array(frame3), warp=left)[:, 4].tolist()) == [1, 2, 3, 4, 5]


def test_low_score_detection_keeps_a_track_alive():
    tracker = CropTrack()
    tracker.update(np.array([box(10, 10) + [0.9]]))
    out = tracker.update(np.array([box(12, 10) + [0.3]]))  # below tau: third association
    assert out[:, 4].tolist() == [1] and out[0, 5] == 0.3
    assert len(tracker.update(np.array([box(600, 10) + [0.3]]))) == 0  # low score never starts one


def test_ids_per_instance_and_reset():
    a, b = CropTrack(), CropTrack()
    dets = np.array([box(10, 10) + [0.9], box(300, 10) + [0.9]])
    assert a.update(dets)[:, 4].tolist() == [1, 2]
    assert b.update(dets)[:, 4].tolist() == [1, 2]
    a.reset()
    assert a.frame_id == 0 and len(a.tracks) == 0
    assert a.update(dets[:1])[:, 4].tolist() == [1]


def test_output_box_options():
    det_mode, kal_mode = CropTrack(TrackerConfig(output_box="detection")), CropTrack()
    for x in (10, 14, 18, 25):
        dets = np.array([box(x, 10) + [0.7]])
        d, k = det_mode.update(dets), kal_mode.update(dets)
    np.testing.assert_array_equal(d[0, :4], box(25, 10))
    assert not np.allclose(k[0, :4], box(25, 10))  # the filtered box lags the jump
    assert abs(k[0, 0] - 25) < 7


def test_class_aware_matching():
    tracker = CropTrack(TrackerConfig(class_aware=True))
    tracker.update(np.array([box(10, 10) + [0.9, 1]]))
    out = tracker.update(np.array([box(10, 10) + [0.9, 2]]))  # same place, other class
    assert len(out) == 0  # not matched; the new class-2 track is unconfirmed


def test_motion_only_is_said_once(caplog):
    tracker = CropTrack()
    with caplog.at_level(logging.INFO, logger="croptrack.tracker"):
        for _ in range(3):
            tracker.update(np.array([box(10, 10) + [0.9]]))
    assert sum("motion-only" in r.message for r in caplog.records) == 1


def test_zero_area_boxes_are_ignored_but_rows_kept():
    tracker = CropTrack()
    out = tracker.update(np.array([[10, 10, 10, 50, 0.9], box(100, 10) + [0.9]]))
    assert out[:, 7].tolist() == [1]


@pytest.mark.parametrize(
    ("dets", "features", "message"),
    [
        (np.ones((3, 4)), None, r"\(N, 5\) or \(N, 6\)"),
        (np.array([[0, 0, 1, np.nan, 0.9]]), None, "row 0 is not finite"),
        (np.array([box(0, 0) + [0.9]]), np.ones((2, 8)), "one row per detection"),
        (np.array([box(0, 0) + [0.9]]), np.full((1, 8), np.inf), "NaN or inf"),
    ],
)
def test_bad_input(dets, features, message):
    with pytest.raises(ValueError, match=message):
        CropTrack().update(dets, features)


def test_feature_width_must_not_change():
    tracker = CropTrack()
    tracker.update(np.array([box(0, 0) + [0.9]]), np.ones((1, 8)))
    with pytest.raises(ValueError, match="8"):
        tracker.update(np.array([box(0, 0) + [0.9]]), np.ones((1, 16)))


def test_embedder_is_called_with_the_frame():
    class Constant:
        def __init__(self):
            self.calls = 0

        def embed(self, frame, boxes):
            self.calls += 1
            assert frame.shape == (100, 100, 3) and boxes.shape == (1, 4)
            return np.ones((len(boxes), 4))

    emb = Constant()
    tracker = CropTrack(embedder=emb)
    tracker.update(np.array([box(0, 0) + [0.9]]), frame=np.zeros((100, 100, 3), np.uint8))
    assert emb.calls == 1 and tracker.tracks.n_features.tolist() == [1]


def test_second_association_needs_the_motion_gate():
    # A track is lost; a look-alike (same feature) appears 300 px away, inside delta (600 px)
    # but far outside where the Kalman filter can have taken the object.
    feat = np.ones((1, 8))

    def run(gate):
        tracker = CropTrack(TrackerConfig(second_gate=gate))
        for _ in range(3):
            tracker.update(np.array([box(10, 10) + [0.9]]), feat)
        tracker.update(np.empty((0, 5)), np.empty((0, 8)))
        return tracker.update(np.array([box(310, 10) + [0.9]]), feat)

    assert run("mahalanobis")[:, 4].tolist() == [2]  # a new track
    assert run("none")[:, 4].tolist() == [1]  # appearance alone re-identified it


def test_reranking_metric_scores_pairs_with_the_k_reciprocal_distance():
    """The `reranking` metric really re-ranks: its tracker-level cost is eq. 5's d* (minimum
    over each track's prototypes), and it differs from the `cosine` metric's on the same state."""
    from croptrack.prototypes import gallery
    from croptrack.reranking import k_reciprocal_distance

    scene = list(crossing_scene())
    costs = {}
    for metric in ("cosine", "reranking"):
        config = TrackerConfig.preset("croptrack").replace(appearance_metric=metric)
        tracker = CropTrack(config)
        for dets, feats, _ in scene[:12]:
            tracker.update(dets, feats)
        dets, feats, _ = scene[12]  # both crossing objects hidden: ten detections
        tracker.frame_id += 1  # a fresh frame for the Gram cache
        unit = feats / np.linalg.norm(feats, axis=1, keepdims=True)
        tracker._has_feature = np.ones(len(dets), bool)
        tracks = np.arange(len(tracker.tracks))
        pairs = np.ones((len(tracks), len(dets)), bool)
        costs[metric] = tracker.appearance_cost(tracks, np.arange(len(dets)), unit, pairs)
    t = tracker.tracks
    owner, protos = gallery(t.n_features, len(config.alphas), config.distinct_prototypes)
    # float32 like the tracker: near-ties at the k-th neighbour resolve by the same rounding
    query = unit.astype(np.float32)
    d_star = k_reciprocal_distance(query, t.banks[owner, protos], k1=20, k2=6, lambda_=0.3)
    expected = np.full((len(t), len(dets)), np.inf)
    np.minimum.at(expected, owner, d_star.T)
    got = costs["reranking"]
    finite = np.isfinite(got)
    assert finite.sum() >= 10  # every static neighbour has an informative pair
    np.testing.assert_allclose(got[finite], expected[finite], atol=1e-5)
    assert np.abs(got[finite] - costs["cosine"][finite]).max() > 0.05


def test_frame_gram_is_sliced_for_subsets_and_rebuilt_otherwise():
    from croptrack.prototypes import gallery
    from croptrack.reranking import original_distance

    tracker = CropTrack(TrackerConfig.preset("croptrack"))
    scene = list(crossing_scene())
    for dets, feats, _ in scene[:5]:
        tracker.update(dets, feats)
    dets, feats, _ = scene[5]
    unit = (feats / np.linalg.norm(feats, axis=1, keepdims=True)).astype(np.float32)
    tracker.frame_id += 1
    t = tracker.tracks

    def expected(tracks, det_idx):
        owner, protos = gallery(t.n_features[tracks], 3, True)
        joint = np.concatenate([unit[det_idx], t.banks[tracks[owner], protos]])
        return original_distance(joint, joint)

    small_t, small_d = np.array([1, 3]), np.array([0, 2, 5])
    all_t, all_d = np.arange(len(t)), np.arange(len(dets))
    first, _ = tracker.appearance.joint_distance(t, small_t, small_d, unit, tracker.frame_id)
    first_cache = tracker.appearance.gram
    np.testing.assert_allclose(first, expected(small_t, small_d), atol=1e-6)
    # Not a subset of the first step's sets: rebuilt, not silently mis-sliced.
    wider, _ = tracker.appearance.joint_distance(t, all_t, all_d, unit, tracker.frame_id)
    assert tracker.appearance.gram is not first_cache
    wider_cache = tracker.appearance.gram
    np.testing.assert_allclose(wider, expected(all_t, all_d), atol=1e-6)
    # A subset of those: sliced from the same matrices.
    sub, _ = tracker.appearance.joint_distance(t, small_t, small_d, unit, tracker.frame_id)
    assert tracker.appearance.gram is wider_cache
    np.testing.assert_allclose(sub, expected(small_t, small_d), atol=1e-6)


# A track's box, then two candidates as on rendered grapes at 30 fps (frame 60 of grapes-01): a
# confident box of a neighbour coming out from behind it, IoU 21 * 103 / 15058 = 0.144, and the
# track's own box scored under tau, IoU 72.2 * 133 / 12457 = 0.771.
TRACK_BOX = [100.0, 100.0, 187.0, 233.0]
NEIGHBOUR = [71.0, 130.0, 121.0, 243.0]
OWN_LOW = [114.8, 96.8, 190.7, 235.0]


def _after_five_frames(config, last_frame):
    tracker = CropTrack(config)
    for _ in range(5):
        tracker.update(np.array([TRACK_BOX + [0.9, 0]]))
    return tracker.update(np.array(last_frame))


def test_a_poor_high_overlap_waits_for_the_low_score_step():
    both = [NEIGHBOUR + [0.9, 0], OWN_LOW + [0.45, 0]]
    out = _after_five_frames(TrackerConfig(camera_motion="none"), both)
    assert out[:, 4].tolist() == [1, 2] and out[0, 7] == 1  # its own low-score box (the
    # neighbour's starts track 2)
    # One gate of IoU > 0.1 on the first association (the previous default) takes the
    # neighbour's box: the swap seen on grapes.
    loose_first = TrackerConfig(camera_motion="none", first_iou_thresh=0.9, loose_thresh=0.0)
    out = _after_five_frames(loose_first, both)
    assert out[:, 4].tolist() == [1] and out[0, 7] == 0


def test_the_loose_pass_keeps_a_low_frame_rate_overlap():
    # Alone, the IoU-0.144 box is the track's (what a low frame rate looks like): the loose pass
    # takes it; the paper's gates (IoU > 0.2, no such pass) lose the track.
    alone = [NEIGHBOUR + [0.9, 0]]
    out = _after_five_frames(TrackerConfig(camera_motion="none"), alone)
    assert out[:, 4].tolist() == [1] and out[0, 7] == 0
    paper = TrackerConfig.preset("croptrack").replace(camera_motion="none")
    assert len(_after_five_frames(paper, alone)) == 0


@pytest.mark.parametrize(("margin", "taker"), [(0.1, 1), (0.0, 2)])
def test_a_new_track_takes_a_box_only_when_it_overlaps_clearly_better(margin, taker):
    # Track 1 stands at x 0-10 for four frames; in frame 5 a jittered second box at x 2-12
    # starts track 2 (unconfirmed). Frame 6 has one box, x 1.2-11.2: IoU 88/112 = 0.786 with
    # track 1's prediction, 92/108 = 0.852 with track 2's (IoU distances 0.214 and 0.148). With
    # the margin track 2's counts 0.248, so track 1 keeps its object; without, track 2 takes it.
    config = TrackerConfig(camera_motion="none", unconfirmed_margin=margin)
    tracker = CropTrack(config.replace(**BYTETRACK_LIVE))
    one, jittered = [0.0, 0.0, 10.0, 10.0, 0.9, 0], [2.0, 0.0, 12.0, 10.0, 0.9, 0]
    for _ in range(4):
        tracker.update(np.array([one]))
    tracker.update(np.array([one, jittered]))
    assert tracker.tracks.ids.tolist() == [1, 2]
    tracker.update(np.array([[1.2, 0.0, 11.2, 10.0, 0.9, 0]]))
    t = tracker.tracks
    assert t.ids[t.last_frame == 6].tolist() == [taker]


@pytest.mark.parametrize(
    ("stage", "b", "box"), [("first.lost_margin", 12.0, 5.8), ("loose.lost_margin", 15.3, 7.5)]
)
@pytest.mark.parametrize(("margin", "taker"), [(0.1, 2), (0.0, 1)])
def test_a_lost_track_gives_way_to_one_seen_in_the_last_frame(stage, b, box, margin, taker):
    # Tracks 1 (x 0-10) and 2 (x b to b + 10) stand still for five frames; track 1's box is then
    # missed twice (lost), track 2's seen. Frame 8 has one box, x box to box + 10. First
    # association: IoU 42/158 = 0.266 with track 1's prediction, 38/162 = 0.235 with track 2's
    # (IoU distances 0.734 and 0.765); loose pass (both under the first gate): 25/175 = 0.143
    # and 22/178 = 0.124 (0.857 and 0.876). With the margin track 2's counts 0.1 less and it
    # takes the box; without, the lost track does.
    tracker = CropTrack(TrackerConfig(camera_motion="none", **{stage: margin}))
    one, two = [0.0, 0.0, 10.0, 10.0, 0.9, 0], [b, 0.0, b + 10.0, 10.0, 0.9, 0]
    for _ in range(5):
        tracker.update(np.array([one, two]))
    for _ in range(2):
        tracker.update(np.array([two]))
    out = tracker.update(np.array([[box, 0.0, box + 10.0, 10.0, 0.9, 0]]))
    assert out[out[:, 7] == 0, 4].tolist() == [taker]


@pytest.mark.parametrize(("missed", "frames", "taker"), [(30, 30, 2), (2, 30, 1), (30, 0, 1)])
def test_a_lost_tracks_margin_grows_with_the_frames_it_coasted(missed, frames, taker):
    # Tracks 1 (x 0-10) and 2 (x 8.5-18.5) stand still for five frames; track 1 is then missed
    # `missed` times. One box, x 3.5-13.5: IoU 6.5/13.5 = 0.481 with track 1's prediction, 5/15
    # = 0.333 with track 2's (IoU distances 0.519 and 0.667, 0.148 apart). The lost track gives
    # way by 0.1 (first.lost_margin), plus 0.1 every `frames` frames it has been lost: 0.2 after
    # 30 (track 2 takes the box), 0.107 after 2 and 0.1 with the margin fixed (track 1 does).
    config = TrackerConfig(camera_motion="none").replace(**{"first.lost_margin_frames": frames})
    tracker = CropTrack(config)
    one, two = [0.0, 0.0, 10.0, 10.0, 0.9, 0], [8.5, 0.0, 18.5, 10.0, 0.9, 0]
    for _ in range(5):
        tracker.update(np.array([one, two]))
    for _ in range(missed):
        tracker.update(np.array([two]))
    out = tracker.update(np.array([[3.5, 0.0, 13.5, 10.0, 0.9, 0]]))
    assert out[out[:, 7] == 0, 4].tolist() == [taker]


def test_a_weak_own_box_competes_with_a_neighbours_confident_one():
    # Two tracks standing still at x 0-10 and 14-24. Then A's own box comes in at score 0.5 and
    # B's box at 0.9, badly placed towards A (x 5-15): IoU 1/3 with A's track, 1/19 with B's.
    a, b = [0.0, 0.0, 10.0, 10.0], [14.0, 0.0, 24.0, 10.0]
    last = np.array([a + [0.5, 0], [5.0, 0.0, 15.0, 10.0, 0.9, 0]])

    def det_index_of_a(config):
        tracker = CropTrack(config.replace(camera_motion="none"))
        for _ in range(5):
            tracker.update(np.array([a + [0.9, 0], b + [0.9, 0]]))
        out = tracker.update(last)
        return out[out[:, 4] == 1, 7].tolist()

    # tau 0.45: both boxes in the first association, A keeps its own (cost 0 against 2/3).
    assert det_index_of_a(TrackerConfig()) == [0]
    # tau 0.6 (the paper): the 0.5 box waits for the low-score step, and by then A has taken
    # B's box (IoU 1/3 > 0.2); B's track is left with nothing it overlaps.
    assert det_index_of_a(TrackerConfig(track_high_thresh=0.6, new_track_thresh=0.6)) == [1]


def test_a_missed_new_track_waits_two_frames_at_30_fps():
    tracker = CropTrack(TrackerConfig().replace(**BYTETRACK_LIVE))
    tracker.update(np.array([box(10, 10) + [0.9]]))
    tracker.update(np.array([box(10, 10) + [0.9], box(500, 500) + [0.9]]))  # newcomer, id 2
    tracker.update(np.empty((0, 5)))
    tracker.update(np.empty((0, 5)))  # missed twice: still waiting
    assert 2 in tracker.tracks.ids.tolist()
    tracker.update(np.empty((0, 5)))  # a third miss removes it (the paper: the first)
    assert 2 not in tracker.tracks.ids.tolist()


def _noise_scale_after(config, box_at, frames=90):
    tracker = CropTrack(config)
    for f in range(frames):
        tracker.update(np.array([box_at(f) + [0.9, 0]]))
    return tracker


def test_process_noise_adapts_to_the_video():
    def accelerating(f):  # exact boxes, 0.1 px/frame^2: constant velocity lags behind
        x = 100 + 0.05 * f * f
        return [x, 100.0, x + 50, 200.0]

    rng = np.random.default_rng(0)

    def jittery(f):  # a static object, every corner jittered by 6 px (std)
        return (np.array([300.0, 100.0, 350.0, 200.0]) + rng.normal(0, 6, 4)).tolist()

    # Jitter makes consecutive innovations alternate: the scale falls to its bound 1/2 (more
    # smoothing). Lagging ones keep pointing the same way: it would rise (less smoothing), but
    # the default keeps it at most ByteTrack's; allowed up to 2, it gets there.
    tracker = _noise_scale_after(TrackerConfig(), jittery)
    assert tracker.motion.noise.scale == pytest.approx(0.5)
    assert _noise_scale_after(TrackerConfig(), accelerating).motion.noise.scale == 1.0
    rising = TrackerConfig(noise_scale_max=2.0)
    assert _noise_scale_after(rising, accelerating).motion.noise.scale == pytest.approx(2.0)
    tracker.reset()
    assert tracker.motion.noise.scale == 1.0
    fixed = TrackerConfig(noise_adaptation=0.0)
    assert _noise_scale_after(fixed, accelerating).motion.noise.scale == 1.0


@pytest.mark.parametrize(("hits", "taker"), [(1, 2), (0, 1)])
def test_a_box_taken_in_passing_does_not_keep_a_gone_objects_track_alive(hits, taker):
    # Track 1 (x 0-10) is matched in frames 1-5, then its object is gone; frame 45 has one box
    # there (taken in passing: track 1, lost 40 frames, is found again), then nothing until
    # frame 80, where a box stands there again. The track buffer is 60 frames: 75 frames after
    # frame 5 track 1 is gone (revival_hits 1: its loss counts from frame 5 until a second
    # match), so frame 80's box starts track 2; ByteTrack's rule (0) counts from frame 45
    # (35 frames), and track 1 takes it.
    config = TrackerConfig(camera_motion="none").replace(**{"lifecycle.revival_hits": hits})
    tracker = CropTrack(config)
    box = np.array([[0.0, 0.0, 10.0, 10.0, 0.9, 0]])
    for frame in range(1, 81):
        out = tracker.update(box if frame <= 5 or frame in (45, 80) else np.empty((0, 6)))
        if frame == 45:
            assert out[out[:, 7] == 0, 4].tolist() == [1]  # found again, either way
    assert tracker.tracks.ids[tracker.tracks.last_frame == 80].tolist() == [taker]
    assert out[:, 4].tolist() == [taker]  # a new track shown at its birth (live)
