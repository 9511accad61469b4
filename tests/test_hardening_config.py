"""Issue 11, class 3: configuration values that passed validation and failed later.

Every value is checked against its field's annotation (an integral float becomes an int), every
YAML file is read strictly (UTF-8, string keys, each once), and each error is one ConfigError
line naming the field and, for a file, file:line.
"""

from fractions import Fraction
from pathlib import Path

import numpy as np
import pytest

from croptrack import CropTrack, TrackerConfig
from croptrack import config as config_module
from croptrack.config import parse_overrides, preset_spec
from croptrack.data.perturb import NoiseParams
from croptrack.data.synth.config import SynthConfig
from croptrack.errors import ConfigError


def _scene(n_frames: int = 5) -> list[tuple[np.ndarray, np.ndarray]]:
    """Three static, well-separated objects, each with its own look: (dets (3, 6), feats)."""
    rng = np.random.default_rng(0)
    looks = np.eye(3, 16)
    frames = []
    for f in range(n_frames):
        dets = np.array(
            [[100.0 + 200 * k + f, 100.0, 150.0 + 200 * k + f, 150.0, 0.9, 0.0] for k in range(3)]
        )
        frames.append((dets, looks + 0.01 * rng.normal(size=looks.shape)))
    return frames


def _ids_per_frame(config: TrackerConfig) -> list[list[int]]:
    tracker = CropTrack(config)
    return [sorted(tracker.update(d, f)[:, 4].astype(int).tolist()) for d, f in _scene()]


def _write(tmp_path: Path, data: bytes, name: str = "mine.yaml") -> Path:
    path = tmp_path / name
    path.write_bytes(data)
    return path


# ------------------------------------------------------------------ typed values


def test_integral_float_for_int_field_is_an_int_and_the_tracker_runs() -> None:
    cfg = TrackerConfig(k1=20.0, k2=3.0, appearance_metric="reranking")
    assert (cfg.k1, cfg.k2) == (20, 3)
    assert type(cfg.k1) is int and type(cfg.k2) is int
    # before: IndexError from the re-ranking's partition on the first frame with features
    assert _ids_per_frame(cfg) == [[1, 2, 3]] * 5


def test_numpy_and_int_numbers_are_stored_as_plain_types(tmp_path: Path) -> None:
    cfg = TrackerConfig(k1=np.int64(12), frame_rate=10, delta_first=np.float64(300.0))
    assert (type(cfg.k1), type(cfg.frame_rate), type(cfg.delta_first)) == (int, float, float)
    path = tmp_path / "out.yaml"
    cfg.to_yaml(path)  # before: yaml RepresenterError on the numpy float
    assert TrackerConfig.from_yaml(path) == cfg
    assert "  delta: 300.0\n" in path.read_text()


@pytest.mark.parametrize(
    ("changes", "message"),
    [
        ({"alphas": "0"}, r"alphas must be a list of numbers, got '0'"),
        ({"alphas": {0.2: "a"}}, r"alphas must be a list of numbers, got \{0\.2: 'a'\}"),
        ({"alphas": {0.5}}, r"alphas must be a list of numbers"),
        ({"alphas": b"\x00"}, r"alphas must be a list of numbers"),
        ({"alphas": ["0.5"]}, r"alphas must be a finite number, got '0.5'"),
        ({"alphas": [False, 0.5]}, r"alphas must be a finite number, got False"),
        ({"alphas": [0.5] * 17}, r"alphas must hold 1 to 16 values, got 17"),
    ],
)
def test_values_accepted_before_are_rejected_naming_the_field(changes, message) -> None:
    with pytest.raises(ConfigError, match=message):
        TrackerConfig(**changes)


def test_messages_stay_one_short_line() -> None:
    with pytest.raises(ConfigError) as exc:
        TrackerConfig(frame_rate=10**400)  # before: OverflowError from math.isfinite
    text = str(exc.value)
    assert text.startswith("frame_rate must be a finite number, got 1000")
    assert "\n" not in text and len(text) < 140


# ------------------------------------------------------------------ YAML files


def test_yaml_float_k1_loads_as_int_and_runs_a_few_frames_with_features(tmp_path: Path) -> None:
    path = _write(tmp_path, b"preset: croptrack\nk1: 20.0\nk2: 3.0\n")
    cfg = TrackerConfig.load(path)
    assert (cfg.k1, cfg.k2, cfg.appearance_metric) == (20, 3, "reranking")
    assert _ids_per_frame(cfg) == [[1, 2, 3]] * 5


@pytest.mark.parametrize(
    ("data", "message"),
    [
        (b"k1: 10\nk1: 12\n", r"mine\.yaml:2: duplicate key 'k1' \(first on line 1\)$"),
        (b"k1: {default: 3,\n     default: 4}\n", r"mine\.yaml:2: duplicate key 'default'"),
        (b"k1: 10\n1: 2\n", r"mine\.yaml:2: key '1' is not a string$"),
        (b"k2: 5\n~: 2\n", r"mine\.yaml:2: key '~' is not a string$"),
        (b"alphas: {0.2: a}\n", r"mine\.yaml:1: key '0\.2' is not a string$"),
        (
            b"k2: 5\nalphas: '0'\n",
            r"mine\.yaml:2: appearance\.alphas must be a list of numbers, got '0'$",
        ),
        (
            b"preset: reid\nk2: 2\nk1: 20.5\n",
            r"mine\.yaml:3: appearance\.k1 must be an integer, got 20\.5$",
        ),
        (b"k1: 10\n# caf\xe9\n", r"mine\.yaml:2: not UTF-8 text \(byte 0xe9\)$"),
        (b"k1: 10\nk2: [1,\n", r"mine\.yaml:3: not valid YAML: expected the node content"),
        (b"k1: 1\nk2: \x00\n", r"mine\.yaml:2: not valid YAML: unacceptable character #x0000$"),
        (
            b"k1: " + b"[" * 5000 + b"]" * 5000,
            r"mine\.yaml:1: not valid YAML: nested too deeply \(more than 20",
        ),
        (
            b"k1: {default: 3, rnage: [1, 9]}\n",
            r"mine\.yaml:1: appearance\.k1: expected a value or \{default",
        ),
    ],
)
def test_bad_yaml_is_one_config_error_naming_file_and_line(tmp_path, data, message) -> None:
    path = _write(tmp_path, data)
    with pytest.raises(ConfigError, match=message) as exc:
        TrackerConfig.from_yaml(path)
    assert str(exc.value).startswith(str(path)) and "\n" not in str(exc.value)


def test_utf8_bom_is_accepted(tmp_path: Path) -> None:
    path = _write(tmp_path, b"\xef\xbb\xbfk1: 12\n")  # before: unknown key '\ufeffk1'
    assert TrackerConfig.from_yaml(path) == TrackerConfig(k1=12)


def test_a_folder_or_a_huge_file_is_a_config_error(tmp_path: Path) -> None:
    with pytest.raises(ConfigError, match="cannot read"):  # before: IsADirectoryError
        TrackerConfig.from_yaml(tmp_path)
    path = _write(tmp_path, b"#" * (2 << 20))
    with pytest.raises(ConfigError, match=r"mine\.yaml: larger than 65536 bytes"):
        TrackerConfig.from_yaml(path)


def test_from_dict_rejects_non_string_keys_and_non_spec_mappings() -> None:
    with pytest.raises(ConfigError, match=r"configuration: unknown tracker parameter 1"):
        TrackerConfig.from_dict({1: 2})  # before: TypeError joining the keys
    with pytest.raises(ConfigError, match=r"alphas: expected a value or \{default: VALUE\}"):
        TrackerConfig.from_dict({"alphas": {0.2: "a"}})  # before: alphas == (0.2,)


def test_preset_files_are_read_as_strictly(tmp_path, monkeypatch) -> None:
    monkeypatch.setattr(config_module.resources, "files", lambda package: tmp_path)
    (tmp_path / "croptrack.yaml").write_text("k1: {default: 20}\nk1: {default: 21}\n")
    with pytest.raises(ConfigError, match=r"presets/croptrack\.yaml:2: duplicate key 'k1'"):
        preset_spec("croptrack")
    (tmp_path / "croptrack.yaml").write_text("k1: {default: 20}\nk_1: {default: 21}\n")
    with pytest.raises(ConfigError, match=r"croptrack\.yaml:2: unknown tracker parameter 'k_1'"):
        preset_spec("croptrack")


# ------------------------------------------------------------------ --set overrides


def test_set_overrides_are_typed_and_strict() -> None:
    got = parse_overrides(["k1=20.0", "frame_rate=10"])
    assert got == {"appearance.k1": 20, "frame_rate": 10.0}  # k1 is now appearance.k1 (noted)
    assert (type(got["appearance.k1"]), type(got["frame_rate"])) == (int, float)
    for items, message in [
        (["k1=[1,"], r"--set 'k1=\[1,': not a YAML value \(expected the node content"),
        (["k1=10", "k1=12"], r"--set 'k1=12': appearance.k1 is set twice"),
        (
            ["alphas='0'"],
            r"--set \"alphas='0'\": appearance\.alphas must be a list of numbers, got '0'",
        ),
        (["alphas={0.2: a}"], r"not a YAML value \(key '0\.2' is not a string\)"),
        (["k2=3.5"], r"--set 'k2=3\.5': appearance\.k2 must be an integer, got 3\.5"),
    ]:
        with pytest.raises(ConfigError, match=message):
            parse_overrides(items)


# ------------------------------------------------------------------ SynthConfig


def test_synth_config_stores_plain_floats_and_string_choices() -> None:
    cfg = SynthConfig(preset="cotton", density=Fraction(5, 2), fps=np.float32(10.0))
    assert (cfg.density, cfg.fps) == (2.5, 10.0)
    assert (type(cfg.density), type(cfg.fps), type(cfg.frame_rate)) == (float, float, float)
    with pytest.raises(ConfigError, match="noise must be a string, got NoiseParams"):
        SynthConfig(preset="cotton", noise=NoiseParams())
