"""`--detector onnx:MODEL.onnx`: tiny YOLO-layout graphs with known boxes, checked by hand.

Each graph outputs a constant tensor (boxes in letterbox coordinates) plus 0 * sum(input), so
that onnxruntime keeps the input and the detector runs the whole path on a real frame.
"""

from __future__ import annotations

import csv
import json
import sys
from pathlib import Path

import cv2
import numpy as np
import pytest

onnx = pytest.importorskip("onnx", reason="onnx is not installed")
pytest.importorskip("onnxruntime", reason="onnxruntime is not installed")

from onnx import TensorProto, helper, numpy_helper  # noqa: E402
from typer.testing import CliRunner  # noqa: E402

from croptrack.cli import app  # noqa: E402
from croptrack.detectors import DETECTORS, DetectorError, load_detector  # noqa: E402
from croptrack.detectors.onnx import OnnxDetector, letterbox, parse_names  # noqa: E402
from croptrack.errors import ConfigError, InputError  # noqa: E402

NAMES = "{0: 'cotton', 1: 'weed'}"


def save_model(path: Path, output: np.ndarray, *, size=(640, 640), names: str | None = None):
    """A 'YOLO' whose output is `output` whatever the image; input (1, 3, *size)."""
    const = numpy_helper.from_array(output.astype(np.float32), "boxes")
    nodes = [
        helper.make_node("Constant", [], ["const"], value=const),
        helper.make_node("ReduceSum", ["images"], ["total"], keepdims=0),
        helper.make_node("Mul", ["total", "zero"], ["nothing"]),
        helper.make_node("Add", ["const", "nothing"], ["output0"]),
    ]
    zero = numpy_helper.from_array(np.zeros((), np.float32), "zero")
    graph = helper.make_graph(
        nodes,
        "tiny-yolo",
        [helper.make_tensor_value_info("images", TensorProto.FLOAT, [1, 3, *size])],
        [helper.make_tensor_value_info("output0", TensorProto.FLOAT, list(output.shape))],
        initializer=[zero],
    )
    return save_graph(path, graph, names)


def save_graph(path: Path, graph, names: str | None = None) -> Path:
    """`graph` as an opset-17 model at `path`, with the class `names` a YOLO export carries."""
    model = helper.make_model(graph, opset_imports=[helper.make_opsetid("", 17)])
    model.ir_version = 8
    if names is not None:
        helper.set_model_props(model, {"names": names})
    onnx.save(model, str(path))
    return path


# Letterbox coordinates (640x640) as cx, cy, w, h, class, score. A 1280x720 frame goes in at
# scale min(640/1280, 640/720) = 0.5 -> 640x360, padded (640 - 360) / 2 = 140 above and below,
# so a frame point is (x / 0.5, (y - 140) / 0.5).
BOXES = [
    (100, 200, 40, 60, 0, 0.9),  # A: (80, 170, 120, 230) -> frame (160, 60, 240, 180)
    (102, 202, 40, 60, 0, 0.8),  # B: same class, IoU with A 2204 / 2596 = 0.85 -> dropped
    (102, 202, 40, 60, 1, 0.7),  # C: other class, same place -> kept
    (300, 300, 50, 50, 0, 0.2),  # D: under conf 0.25 -> dropped
    (620, 495, 60, 20, 1, 0.6),  # E: (590, 485, 650, 505): over the right edge and bottom
]
EXPECTED = np.array(
    [
        [160, 60, 240, 180, 0.9, 0],  # A
        [164, 64, 244, 184, 0.7, 1],  # C
        [1180, 690, 1280, 720, 0.6, 1],  # E: x2 1300 -> 1280 and y2 730 -> 720 (clipped)
    ]
)


def v8_output(boxes=BOXES, n_classes: int = 2, n: int = 8) -> np.ndarray:
    """(1, 4+C, N): rows cx, cy, w, h, then C class scores; unused anchors score 0."""
    out = np.zeros((1, 4 + n_classes, n), np.float32)
    for j, (cx, cy, w, h, c, s) in enumerate(boxes):
        out[0, :4, j] = cx, cy, w, h
        out[0, 4 + c, j] = s
    return out


def v5_output(boxes=BOXES, n_classes: int = 2, n: int = 8) -> np.ndarray:
    """(1, N, 5+C): cx, cy, w, h, objectness, C class scores; score = obj * class score."""
    out = np.zeros((1, n, 5 + n_classes), np.float32)
    for j, (cx, cy, w, h, c, s) in enumerate(boxes):
        out[0, j, :5] = cx, cy, w, h, 0.5  # objectness 0.5 ...
        out[0, j, 5 + c] = 2 * s  # ... times 2s: the score s again (D: 0.2 < 0.25)
        out[0, j, 5 + 1 - c] = s / 2  # the other class: lower, never the best
    return out


FRAME = np.full((720, 1280, 3), 50, np.uint8)


@pytest.mark.parametrize("make", [v8_output, v5_output], ids=["v8", "v5"])
def test_letterbox_threshold_nms_and_clipping(tmp_path: Path, make) -> None:
    path = save_model(tmp_path / "m.onnx", make())
    det = load_detector(f"onnx:{path}")
    out = det(FRAME)
    assert out.shape == (3, 6)
    order = np.argsort(-out[:, 4])  # NMS returns by score; sort anyway
    np.testing.assert_allclose(out[order], EXPECTED, atol=1e-4)
    assert det.detector.layout == ("v8" if make is v8_output else "v5")


def test_letterbox_pads_and_centres() -> None:
    image, gain, pad = letterbox(FRAME, (640, 640))
    assert image.shape == (640, 640, 3) and gain == 0.5 and pad == (0, 140)
    assert (image[:140] == 114).all() and (image[500:] == 114).all()
    assert (image[140:500] == 50).all()
    # Dynamic-size models: pad only to a multiple of 32, (640 - 360) % 32 = 24 -> 12 each side.
    image, gain, pad = letterbox(FRAME, (640, 640), rect=True)
    assert image.shape == (384, 640, 3) and pad == (0, 12)


def test_dynamic_input_uses_640_and_the_stride(tmp_path: Path) -> None:
    # The same boxes shifted to the rect letterbox: pad top 12 instead of 140.
    shifted = [(cx, cy - 128, w, h, c, s) for cx, cy, w, h, c, s in BOXES]
    path = save_model(tmp_path / "m.onnx", v8_output(shifted), size=("h", "w"))
    det = OnnxDetector(path)
    assert det.input_size == (640, 640) and det.rect
    out = det(FRAME)
    np.testing.assert_allclose(out[np.argsort(-out[:, 4])], EXPECTED, atol=1e-4)


def test_options_in_the_spec(tmp_path: Path) -> None:
    path = save_model(tmp_path / "m.onnx", v8_output())
    low = load_detector(f"onnx:{path}?conf=0.1")  # D (0.2) now kept
    assert len(low(FRAME)) == 4
    strict = load_detector(f"onnx:{path}?iou=0.95")  # A and B (IoU 0.85) both kept
    assert len(strict(FRAME)) == 4
    only_weeds = load_detector(f"onnx:{path}?classes=1&max_det=1")
    np.testing.assert_allclose(only_weeds(FRAME), EXPECTED[1:2], atol=1e-4)
    assert load_detector(f"onnx:{path}?conf=0.95")(FRAME).shape == (0, 6)  # nothing left
    with pytest.raises(InputError, match="input is fixed at 640x640, size=320"):
        load_detector(f"onnx:{path}?size=320")
    for bad, match in [
        ("conf=2", r"conf='2': expected score threshold in \[0, 1\]"),
        ("nope=1", "unknown option 'nope'"),
        ("layout=v9", "layout='v9'"),
        ("conf", "options must be key=value"),
    ]:
        with pytest.raises(ConfigError, match=match):
            load_detector(f"onnx:{path}?{bad}")


def test_class_names_from_metadata(tmp_path: Path) -> None:
    path = save_model(tmp_path / "m.onnx", v8_output(), names=NAMES)
    det = load_detector(f"onnx:{path}")
    assert det.names == {0: "cotton", 1: "weed"}
    bare = load_detector(f"onnx:{save_model(tmp_path / 'bare.onnx', v8_output())}")
    assert bare.names is None
    assert parse_names("__import__('os').system('echo hi')") is None  # never evaluated
    assert parse_names("{'a': 'b'}") is None and parse_names("[1, 2]") is None
    assert parse_names("{0: 'x', 1: 2}") is None and parse_names("{0: 'x'") is None


def test_names_decide_a_small_ambiguous_output(tmp_path: Path) -> None:
    # (1, 8, 8) fits both layouts; 4 names make it (1, 4+4, N) -> v8, 3 make it (1, N, 5+3).
    v8 = v8_output(n_classes=4, n=8)
    four = "{0: 'a', 1: 'b', 2: 'c', 3: 'd'}"
    assert OnnxDetector(save_model(tmp_path / "a.onnx", v8, names=four)).layout == "v8"
    v5 = v5_output(n_classes=3, n=8)
    three = "{0: 'a', 1: 'b', 2: 'c'}"
    assert OnnxDetector(save_model(tmp_path / "b.onnx", v5, names=three)).layout == "v5"


@pytest.mark.parametrize("shape", [(1, 3, 4), (1, 100), (2, 6, 8)])
def test_unexpected_output_shape_names_the_shape(tmp_path: Path, shape) -> None:
    path = save_model(tmp_path / "m.onnx", np.zeros(shape, np.float32))
    with pytest.raises(InputError, match=r"output shape") as info:
        load_detector(f"onnx:{path}")
    message = str(info.value)
    assert str(path) in message and str(shape) in message
    assert "(1, 4+C, N)" in message and "(1, N, 5+C)" in message


def test_missing_or_invalid_model_names_the_file(tmp_path: Path) -> None:
    with pytest.raises(InputError, match="ONNX model file not found") as info:
        load_detector(f"onnx:{tmp_path / 'none.onnx'}")
    assert str(tmp_path / "none.onnx") in str(info.value)
    junk = tmp_path / "junk.onnx"
    junk.write_bytes(b"not a model")
    with pytest.raises(InputError, match="not a readable ONNX model") as info:
        load_detector(f"onnx:{junk}")
    assert str(junk) in str(info.value) and "\n" not in str(info.value)
    with pytest.raises(ConfigError, match="needs the model's path"):
        load_detector("onnx:?conf=0.5")


def test_registry_lists_the_built_in_kinds() -> None:
    assert {"onnx", "yolo"} <= set(DETECTORS)


def _write_video(path: Path, n: int = 12, size=(320, 180)) -> Path:
    writer = cv2.VideoWriter(str(path), cv2.VideoWriter_fourcc(*"mp4v"), 10, size)
    assert writer.isOpened()
    for i in range(n):
        frame = np.full((size[1], size[0], 3), 40 + 10 * i, np.uint8)
        writer.write(frame)
    writer.release()
    return path


def test_track_a_video_with_an_onnx_detector(tmp_path: Path) -> None:
    """End to end, offline: `croptrack track video.mp4 --detector onnx:model.onnx`."""
    # 320x180 into 64x64: scale 0.2, 64x36 padded 14 above -> frame = (x / 0.2, (y - 14) / 0.2).
    boxes = [(10, 24, 8, 8, 0, 0.9), (50, 40, 8, 8, 1, 0.8)]  # (30, 30, 70, 70), (230, 110, ..)
    model = save_model(tmp_path / "m.onnx", v8_output(boxes), size=(64, 64), names=NAMES)
    video = _write_video(tmp_path / "field.mp4")
    out = tmp_path / "out"
    args = ["track", str(video), "--detector", f"onnx:{model}?conf=0.5", "--embedder", "hsv"]
    result = CliRunner().invoke(app, [*args, "--out", str(out), "--no-progress"])
    assert result.exit_code == 0, result.output
    rows = np.loadtxt(out / "field.txt", delimiter=",", ndmin=2)
    assert len(np.unique(rows[:, 1])) == 2 and rows[:, 0].max() == 12
    first = rows[rows[:, 0] == 12][:, 2:6]  # MOT: left, top, width, height
    np.testing.assert_allclose(
        sorted(first.tolist()), [[30, 30, 40, 40], [230, 110, 40, 40]], atol=1
    )
    counts = {r["class"]: r["objects"] for r in csv.DictReader((out / "counts.csv").open())}
    assert counts == {"0": "1", "1": "1", "all": "2"}
    assert json.loads((out / "summary.json").read_text())["detections"].startswith("onnx:")


def test_wrong_output_shape_is_one_cli_line(tmp_path: Path) -> None:
    model = save_model(tmp_path / "m.onnx", np.zeros((1, 3, 4), np.float32), size=(64, 64))
    video = _write_video(tmp_path / "v.mp4", n=2)
    args = ["track", str(video), "--detector", f"onnx:{model}", "--out", str(tmp_path / "o")]
    result = CliRunner().invoke(app, [*args, "--no-progress"])
    assert result.exit_code == 2, result.output
    lines = result.output.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith(f"error: {model}: output shape (1, 3, 4)")


PLUGIN = """
import numpy as np

def detect(frame):
    return np.array([[1, 2, 11, 12, 0.9, 3]])

def broken(frame):
    raise RuntimeError("weights not loaded\\nsecond line")

def wrong(frame):
    return np.zeros((2, 3))
"""


def test_plugin_in_the_current_folder_is_found(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    (tmp_path / "field_plugin_cwd.py").write_text(PLUGIN)
    monkeypatch.chdir(tmp_path)
    monkeypatch.delitem(sys.modules, "field_plugin_cwd", raising=False)
    det = load_detector("field_plugin_cwd:detect")
    assert det(FRAME).tolist() == [[1, 2, 11, 12, 0.9, 3]]
    assert str(tmp_path) not in sys.path  # only for the import
    with pytest.raises(DetectorError, match=r"^field_plugin_cwd:broken failed on frame 1: Run"):
        load_detector("field_plugin_cwd:broken")(FRAME)
    with pytest.raises(DetectorError, match=r"^field_plugin_cwd:wrong on frame 1 must return"):
        load_detector("field_plugin_cwd:wrong")(FRAME)
