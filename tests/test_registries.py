"""One registry class (croptrack.registry) for embedders, detectors, camera motions and presets:
each lists its names without importing its entries, says an unknown name in one line with the
known ones, and takes a new entry in one line."""

from __future__ import annotations

import subprocess
import sys
from collections.abc import Iterator
from pathlib import Path

import numpy as np
import pytest

from croptrack import TrackerConfig
from croptrack.appearance import EMBEDDER_FACTORIES, get_embedder
from croptrack.cmc import CAMERA_MOTION, get_camera_motion
from croptrack.detectors import DETECTORS, load_detector
from croptrack.errors import ConfigError
from croptrack.presets import PRESET_FILES, PRESETS
from croptrack.registry import Registry

REGISTRIES = {
    "embedder": (EMBEDDER_FACTORIES, ("mobilenet", "mobilenet-global", "hsv", "onnx:PATH")),
    "detector kind": (DETECTORS, ("onnx", "yolo")),
    "camera motion": (CAMERA_MOTION, ("none", "detections", "sparse-flow", "orb")),
    "preset": (PRESET_FILES, ("default", "bytetrack", "reid", "reranking", "greedy")),
}


@pytest.fixture
def scratch() -> Iterator[list[tuple[Registry, str]]]:
    """(registry, name) pairs a test registered, taken out again after it."""
    added: list[tuple[Registry, str]] = []
    yield added
    for registry, name in added:
        del registry[name]


@pytest.mark.parametrize("kind", sorted(REGISTRIES))
def test_each_registry_lists_its_names_in_order(kind):
    registry, first = REGISTRIES[kind]
    assert registry.kind == kind
    assert registry.names()[: len(first)] == first
    assert list(registry) == list(registry.names()) and len(registry) == len(registry.names())
    assert all(name in registry for name in first) and "no-such-name" not in registry


@pytest.mark.parametrize("kind", sorted(REGISTRIES))
def test_every_entry_resolves(kind):
    registry, _ = REGISTRIES[kind]
    for name in registry:
        entry = registry.get(name)
        assert isinstance(entry, Path) if kind == "preset" else callable(entry), name


@pytest.mark.parametrize("kind", sorted(REGISTRIES))
def test_an_unknown_name_is_one_line_listing_the_known_ones(kind):
    registry, _ = REGISTRIES[kind]
    with pytest.raises(ConfigError) as info:
        registry.get("no-such-name")
    message = str(info.value)
    assert "\n" not in message
    assert message == f"unknown {kind} 'no-such-name'; choose one of {', '.join(registry)}"
    assert registry.get("no-such-name", None) is None  # a default: as a mapping's get


def test_the_callers_say_unknown_names_the_same_way():
    with pytest.raises(ConfigError, match=r"^unknown embedder 'resnet'; choose one of mobilenet,"):
        get_embedder("resnet")
    with pytest.raises(ConfigError, match=r"^unknown camera motion 'gyro'; choose one of none,"):
        get_camera_motion("gyro")
    assert PRESETS == PRESET_FILES.names()
    assert PRESET_FILES.get("default").name == "default.yaml"


def test_the_names_list_without_importing_the_entries():
    script = (
        "import sys; from croptrack.appearance import EMBEDDER_FACTORIES; "
        "from croptrack.detectors import DETECTORS; from croptrack.cmc import CAMERA_MOTION; "
        "from croptrack.presets import PRESETS; "
        "names = [*EMBEDDER_FACTORIES.names(), *DETECTORS.names(), *CAMERA_MOTION.names()]; "
        "heavy = {'cv2', 'onnxruntime', 'croptrack.detectors.onnx', 'croptrack.cmc.frames', "
        "'croptrack.appearance.mobilenet', 'croptrack.appearance.hsv'}; "
        "print(len(names) > 10, sorted(heavy & set(sys.modules)))"
    )
    out = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True, check=True)
    assert out.stdout.split() == ["True", "[]"]


class _Constant:
    """An embedder of one fixed feature per box."""

    def __init__(self, value: float = 1.0) -> None:
        self.value = value

    def embed(self, frame: np.ndarray, boxes: np.ndarray) -> np.ndarray:
        return np.full((len(boxes), 2), self.value, dtype=np.float32)


def test_a_new_embedder_is_one_line(scratch):
    EMBEDDER_FACTORIES.register("constant", _Constant)
    scratch.append((EMBEDDER_FACTORIES, "constant"))
    emb = get_embedder("constant", value=0.5, threads=1)  # options, and the context it skips
    assert emb.embed(np.zeros((4, 4, 3), np.uint8), np.zeros((3, 4))).tolist() == [[0.5] * 2] * 3


def test_a_new_camera_motion_is_one_line_and_a_config_value(scratch):
    @CAMERA_MOTION.register("still")
    def still(frame_rate: float = 30.0):
        return "estimator"

    scratch.append((CAMERA_MOTION, "still"))
    assert get_camera_motion("still") == "estimator"
    assert TrackerConfig(camera_motion="still").camera_motion == "still"


def test_a_new_detector_kind_is_one_line_by_path(scratch):
    DETECTORS.register("nothing", "test_registries:_no_detector")
    scratch.append((DETECTORS, "nothing"))
    det = load_detector("nothing:any text")
    assert det.source == "nothing:any text" and det(np.zeros((4, 4, 3), np.uint8)).shape == (0, 6)


def _no_detector(rest: str):
    """A detector kind's factory: the text after the prefix -> a detector of no boxes."""
    return lambda frame: np.empty((0, 6))


def test_register_refuses_a_taken_name_and_assignment_replaces():
    motion_models = Registry("motion model")  # as a package beside its parts would hold one
    motion_models.register("constant-velocity", "croptrack.kalman:KalmanFilter")
    with pytest.raises(ConfigError, match="'constant-velocity' is already registered"):
        motion_models.register("constant-velocity", object())
    replacement = object()
    motion_models["constant-velocity"] = replacement
    assert motion_models.get("constant-velocity") is replacement
    for bad in ("", "  ", None):
        with pytest.raises(ConfigError, match="must be a non-empty string"):
            motion_models.register(bad, object())
    for bad in ("croptrack.kalman", ":KalmanFilter", "croptrack.kalman:"):
        with pytest.raises(ConfigError, match="expected a 'module:attribute' path"):
            motion_models.register("xyah", bad)
    assert motion_models.names() == ("constant-velocity",)
    assert repr(motion_models) == "Registry('motion model': constant-velocity)"
