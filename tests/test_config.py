"""TrackerConfig: paper defaults, presets, validation, YAML."""

import dataclasses

import pytest

from croptrack import PRESETS, TrackerConfig
from croptrack.config import search_space
from croptrack.errors import ConfigError


def test_paper_preset():
    c = TrackerConfig.preset("croptrack")
    assert (c.track_high_thresh, c.track_low_thresh, c.delta_first, c.first_iou_thresh) == (
        0.6,
        0.1,
        600.0,
        0.8,
    )
    assert (c.track_buffer, c.appearance_weight, c.alphas) == (30, 0.75, (0.1, 0.5, 0.9))
    assert (c.k1, c.k2, c.lambda_r, c.nsa, c.first_association) == (20, 6, 0.3, "paper", "greedy")
    assert (c.camera_motion, c.third_on_lost, c.unconfirmed_first) == ("none", False, False)
    assert (c.third_thresh, c.unconfirmed_thresh, c.iou_buffer, c.lost_motion) == (
        0.5,
        0.7,
        0.0,
        "own",
    )


def test_default_is_the_paper_with_the_field_departures():
    """TrackerConfig() = preset `default` = the paper's CropTrack with exactly these changes."""
    assert TrackerConfig.preset("default") == TrackerConfig()
    departures = {
        "track_buffer": 60,
        "loose_thresh": 0.9,
        "noise_adaptation": 0.1,
        "third_thresh": 0.9,
        "track_high_thresh": 0.45,
        "new_track_thresh": 0.45,
        "unconfirmed_thresh": 0.9,
        "unconfirmed_first": True,
        "unconfirmed_margin": 0.1,
        "first.lost_margin": 0.1,
        "camera_motion": "auto",
        "appearance_metric": "cosine",
        "unconfirmed_buffer": 2,
        "first_association": "iou",
        "aspect_noise": 0.1,
        "output_box": "kalman",
        "backfill": True,
        "min_hits": 3,
        "motion_reid.gate": 1.0,  # on, with its section's defaults
        "motion.birth_motion": "neighbours",
        "gaps.max_frames": 3,  # on, with its section's defaults
        "smoothing.lag": 3,
        "crossings.threshold": 0.45,  # on, with its section's defaults
        "refinds.size": 0.5,  # on, with its section's defaults
        "lifecycle.revival_hits": 1,
    }
    assert TrackerConfig.preset("croptrack").replace(**departures) == TrackerConfig()


def test_ladder_switches_one_thing_at_a_time():
    p = {name: TrackerConfig.preset(name) for name in PRESETS}
    assert (p["bytetrack"].appearance_metric, p["bytetrack"].first_association) == ("none", "iou")
    assert p["reid"].appearance_metric == "cosine"
    assert p["reranking"].appearance_metric == "reranking"
    assert p["reranking"].replace(appearance_metric="cosine") == p["reid"]
    assert p["greedy"].first_association == "greedy" and p["greedy"].nsa == "off"
    assert p["greedy"].replace(nsa="paper") == p["croptrack"]
    assert p["hungarian"] == p["croptrack"].replace(first_association="hungarian")
    ref = p["reference"]
    assert (ref.nsa, ref.delta_second, ref.k1, ref.k2, ref.output_box) == (
        "off",
        300.0,
        15,
        5,
        "kalman",
    )


def test_track_buffer_follows_frame_rate():
    assert TrackerConfig(track_buffer=30).max_time_lost == 30
    assert TrackerConfig(frame_rate=10, track_buffer=30).max_time_lost == 10
    assert TrackerConfig(frame_rate=10).max_time_lost == 20
    assert TrackerConfig(frame_rate=60, track_buffer=30).max_time_lost == 60


@pytest.mark.parametrize(
    ("changes", "message"),
    [
        ({"track_high_thresh": 1.5}, "detections.high_thresh must be in"),
        ({"nsa": "on"}, "nsa must be one of"),
        ({"k1": 2.5}, "k1 must be an integer"),
        ({"class_aware": "yes"}, "class_aware must be true or false"),
        ({"alphas": (0.1, 1.2)}, "alphas must each be in"),
        ({"track_low_thresh": 0.7}, "must not exceed"),
        ({"delta_first": float("nan")}, "finite"),
    ],
)
def test_validation(changes, message):
    with pytest.raises(ConfigError, match=message):
        TrackerConfig(**changes)


def test_unknown_preset_and_keys():
    with pytest.raises(ConfigError, match="unknown preset 'deepsort'"):
        TrackerConfig.preset("deepsort")
    with pytest.raises(ConfigError, match="unknown tracker parameter"):
        TrackerConfig().replace(tau=0.5)


def test_yaml_round_trip_and_user_files(tmp_path):
    cfg = TrackerConfig.preset("reference").replace(track_buffer=45)
    path = tmp_path / "mine.yaml"
    cfg.to_yaml(path)
    assert TrackerConfig.from_yaml(path) == cfg
    user = tmp_path / "user.yaml"
    user.write_text("preset: bytetrack\ntrack_buffer: 60\n")
    assert TrackerConfig.load(user) == TrackerConfig.preset("bytetrack").replace(track_buffer=60)
    user.write_text("track_bufer: 60\n")
    with pytest.raises(ConfigError, match=r"user\.yaml:1: unknown tracker parameter .track_bufer."):
        TrackerConfig.from_yaml(user)
    user.write_text("- 1\n- 2\n")
    with pytest.raises(ConfigError, match="expected a mapping"):
        TrackerConfig.from_yaml(user)
    with pytest.raises(ConfigError, match="no such configuration file"):
        TrackerConfig.load(tmp_path / "missing.yaml")


def test_search_space_has_ranges_inside_validation_bounds():
    space = search_space("croptrack")
    expected = {"default": 0.6, "type": "uniform", "range": [0.3, 0.8]}
    assert space["detections.high_thresh"] == expected
    for key, spec in space.items():
        values = spec.get("range", spec.get("options"))
        for v in values:
            TrackerConfig().replace(**{key: v})  # every end of every range is a valid value


def test_parse_overrides_reads_yaml_values_but_keeps_choice_words():
    from croptrack.config import parse_overrides

    got = parse_overrides(
        ["second_gate=none", "nsa = off", "appearance_gate=0.3", "k1=12", "fuse_score_first=true"]
    )
    assert got == {  # flat names of before the sections, read as their new names
        "second.gate": "none",
        "motion.nsa": "off",
        "appearance.gate": 0.3,
        "appearance.k1": 12,
        "first.fuse_score": True,
    }
    assert parse_overrides(["appearance.alphas=[0.2, 0.8]"]) == {"appearance.alphas": [0.2, 0.8]}
    for bad, message in [
        ("k1", "expected KEY=VALUE"),
        ("nope=1", "unknown tracker parameter 'nope'"),
        ("k1=abc", "k1 must be an integer"),
        ("second_gate=maybe", "second.gate must be one of"),
    ]:
        with pytest.raises(ConfigError, match=message):
            parse_overrides([bad])


# ------------------------------------------------------------------ sections


def test_sections_hold_the_parts_values_and_none_is_off():
    from croptrack.config import _SECTIONS, Section

    cfg = TrackerConfig()
    top = [f.name for f in dataclasses.fields(cfg) if f.name not in _SECTIONS]
    assert len(top) <= 12
    assert all(isinstance(getattr(cfg, s), Section | None) for s in _SECTIONS)
    assert cfg.leftover is None and cfg.occlusion is None and cfg.lifecycle.birth_overlap is None
    assert TrackerConfig.preset("croptrack").loose is None  # the paper has no loose pass
    assert TrackerConfig.preset("pinesort").leftover.thresh == 0.9
    assert TrackerConfig.preset("fasttracker").occlusion.cover == 0.7
    # the switch at its old "off" value turns the section off, and back on from its defaults
    assert cfg.replace(loose_thresh=0.0).loose is None
    assert cfg.replace(**{"occlusion.cover": 1.0}).occlusion is None
    assert cfg.replace(**{"occlusion.cover": 0.5}).occlusion.frames == 10
    assert cfg.replace(occlusion={"cover": 0.5}) == cfg.replace(occlusion_cover=0.5)
    with pytest.raises(ConfigError, match="first must be a mapping"):
        TrackerConfig(first=None)


def test_flat_names_still_construct_read_and_replace():
    cfg = TrackerConfig(first_iou_thresh=0.5, k1=12, occlusion_cover=0.6)
    assert (cfg.first.iou_thresh, cfg.appearance.k1, cfg.occlusion.cover) == (0.5, 12, 0.6)
    assert (cfg.first_iou_thresh, cfg.k1, cfg.occlusion_cover) == (0.5, 12, 0.6)
    assert TrackerConfig().leftover_thresh == 0.0 and TrackerConfig().birth_overlap == 1.0
    assert cfg.replace(first_iou_thresh=0.7) == cfg.replace(**{"first.iou_thresh": 0.7})
    assert TrackerConfig(**cfg.to_dict()) == cfg
    assert cfg.to_dict()["first"]["iou_thresh"] == 0.5 and cfg.to_dict()["leftover"] is None
    with pytest.raises(ConfigError, match="unknown tracker parameter"):
        TrackerConfig(first_iou_threshold=0.5)


def test_flat_keys_in_files_and_set_are_read_with_a_note_of_the_new_name(tmp_path, caplog):
    from croptrack.config import parse_overrides

    user = tmp_path / "user.yaml"
    user.write_text("preset: bytetrack\nfirst_iou_thresh: 0.6\nsecond:\n  thresh: 0.7\n")
    cfg = TrackerConfig.load(user)
    assert (cfg.first.iou_thresh, cfg.second.thresh) == (0.6, 0.7)
    assert "user.yaml:2: first_iou_thresh is now named first.iou_thresh" in caplog.text
    assert parse_overrides(["first_iou_thresh=0.7"]) == {"first.iou_thresh": 0.7}
    assert "--set first_iou_thresh: now named first.iou_thresh" in caplog.text
    assert parse_overrides(["first.iou_thresh=0.7"]) == {"first.iou_thresh": 0.7}
    user.write_text("first:\n  iou_thresh: 1.5\n")
    with pytest.raises(ConfigError, match=r"user\.yaml:2: first\.iou_thresh must be in"):
        TrackerConfig.load(user)


def test_a_value_the_chosen_parts_never_read_is_a_warning_naming_the_part(tmp_path, caplog):
    from croptrack.config import parse_overrides

    parse_overrides(["first.delta=300", "occlusion.frames=5", "first.iou_thresh=0.7"])
    said = [r.getMessage() for r in caplog.records if r.levelname == "WARNING"]
    assert any("first.delta: never read" in s and "greedy" in s for s in said)
    assert any("occlusion.frames: never read" in s and "occlusion.cover" in s for s in said)
    assert not any("first.iou_thresh" in s for s in said)
    caplog.clear()
    user = tmp_path / "user.yaml"
    user.write_text("preset: bytetrack\nsecond:\n  thresh: 0.7\n")
    TrackerConfig.load(user)
    assert "second.thresh: never read: the second association" in caplog.text
    for name in PRESETS:  # no preset sets a value its parts never read in its own file
        caplog.clear()
        TrackerConfig.preset(name)
        assert "never read" not in caplog.text, name
