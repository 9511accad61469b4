"""`--detector onnx:MODEL.onnx`: a YOLO detector exported to ONNX, run by onnxruntime.

Robots run detectors exported to ONNX, offline and without torch: this reads the two YOLO
export layouts, Ultralytics YOLOv8/11 `(1, 4+C, N)` (cx, cy, w, h, C class scores) and
YOLOv5 `(1, N, 5+C)` (cx, cy, w, h, objectness, C class scores), and does what `yolo predict`
does around the network: letterbox, score threshold, class-aware NMS, boxes back to the frame.

Spec: `onnx:PATH[?key=value&...]`, e.g. `onnx:best.onnx?conf=0.3&iou=0.5&classes=0,2`; keys
are OnnxDetector's options (see OPTIONS).
"""

from __future__ import annotations

import ast
import math
from collections.abc import Callable
from pathlib import Path
from typing import Any
from urllib.parse import parse_qsl

import cv2
import numpy as np

from croptrack.appearance.onnx_model import DEVICES, first_line, open_model, ort_errors
from croptrack.errors import ConfigError, InputError

__all__ = ["LAYOUTS", "OPTIONS", "OnnxDetector", "letterbox", "parse_names", "pick_layout"]

DEFAULT_SIZE = 640  # input side for models exported with dynamic H, W (Ultralytics' default)
STRIDE = 32  # YOLO's largest stride: dynamic inputs are padded to a multiple of it
PAD_VALUE = 114  # Ultralytics' letterbox grey
LAYOUTS = {"v8": "YOLOv8/11 (1, 4+C, N)", "v5": "YOLOv5 (1, N, 5+C)"}
# Bounds on what a model file or a spec may ask for, checked before anything is allocated: a
# 4096 x 4096 input is a 200 MB float32 blob (a 451-byte model declaring 20000 x 20000 asked
# for 5.9 GB); YOLO exports use 320 to 1920.
MAX_SIDE = 4096
MAX_DET = 10_000
MAX_THREADS = 64


def _unit(text: str) -> float:
    value = float(text)
    if not 0 <= value <= 1:  # NaN fails too
        raise ValueError("not in [0, 1]")
    return value


def _bounded(high: int) -> Callable[[str], int]:
    def parse(text: str) -> int:
        value = int(text)
        if not 1 <= value <= high:
            raise ValueError(f"not in 1..{high}")
        return value

    return parse


def _classes(text: str) -> tuple[int, ...]:
    values = tuple(int(c) for c in text.split(","))
    if any(c < 0 for c in values):
        raise ValueError("negative class")
    return values


def _choice(*allowed: str) -> Callable[[str], str]:
    def parse(text: str) -> str:
        if text not in allowed:
            raise ValueError(f"not one of {', '.join(allowed)}")
        return text

    return parse


# Spec keys -> (parser, what the user reads in an error).
OPTIONS: dict[str, tuple[Callable[[str], Any], str]] = {
    "conf": (_unit, "score threshold in [0, 1]"),
    "iou": (_unit, "NMS IoU threshold in [0, 1]"),
    "classes": (_classes, "comma-separated class ids to keep"),
    "size": (_bounded(MAX_SIDE), f"input side for a model with dynamic H, W, 1..{MAX_SIDE}"),
    "max_det": (_bounded(MAX_DET), f"most boxes a frame, 1..{MAX_DET}"),
    "layout": (_choice("auto", *LAYOUTS), "auto, v8 or v5"),
    "device": (_choice(*DEVICES), ", ".join(DEVICES)),
    "threads": (_bounded(MAX_THREADS), f"onnxruntime intra-op threads, 1..{MAX_THREADS}"),
}


def parse_spec(rest: str) -> tuple[Path, dict[str, Any]]:
    """`PATH?k=v&k=v` (what follows `onnx:`) as the model path and OnnxDetector's options."""
    path, _, query = rest.partition("?")
    if not path.strip():
        raise ConfigError("--detector onnx:MODEL.onnx needs the model's path after 'onnx:'")
    try:
        pairs = parse_qsl(query, keep_blank_values=True, strict_parsing=bool(query))
    except ValueError:
        raise ConfigError(f"--detector onnx:{rest}: options must be key=value&key=value") from None
    options: dict[str, Any] = {}
    for key, text in pairs:
        if key not in OPTIONS:
            raise ConfigError(
                f"--detector onnx: unknown option {key!r}; known: {', '.join(OPTIONS)}"
            )
        parse, what = OPTIONS[key]
        try:
            options[key] = parse(text)
        except ValueError:
            raise ConfigError(f"--detector onnx: {key}={text!r}: expected {what}") from None
    return Path(path.strip()), options


def parse_names(text: str | None) -> dict[int, str] | None:
    """Class names from Ultralytics' `names` metadata (`"{0: 'person', ...}"`), else None.

    ast.literal_eval, never eval: the string comes from a model file, not from the user.
    """
    if not text:
        return None
    try:
        names = ast.literal_eval(text)
    except (ValueError, SyntaxError, TypeError, MemoryError, RecursionError):
        return None
    if not isinstance(names, dict) or not names:
        return None
    if not all(isinstance(k, int) and isinstance(v, str) for k, v in names.items()):
        return None
    return dict(sorted(names.items()))


def pick_layout(shape: tuple[int, ...], n_classes: int | None = None, layout: str = "auto") -> str:
    """The layout, "v8" or "v5", of an output of `shape`; ValueError naming the shape if none.

    Both fit a small output, so the class count from the names decides where known, else the
    larger side is the boxes (thousands of anchors against 4+C or 5+C rows).
    """
    fits = {"v8": False, "v5": False}
    if len(shape) == 3 and shape[0] == 1:
        fits = {"v8": shape[1] >= 5, "v5": shape[2] >= 6}
        if n_classes is not None:
            fits = {"v8": shape[1] == 4 + n_classes, "v5": shape[2] == 5 + n_classes}
    found = [k for k, ok in fits.items() if ok and layout in ("auto", k)]
    if not found:
        classes = f" with C = {n_classes} (the model's names)" if n_classes is not None else ""
        asked = f", layout={layout} asked for" if layout != "auto" else ""
        supported = " or ".join(LAYOUTS.values())
        raise ValueError(f"output shape {tuple(shape)} is not {supported}{classes}{asked}")
    if len(found) == 2:
        return "v8" if shape[1] <= shape[2] else "v5"
    return found[0]


def letterbox(
    frame: np.ndarray, size: tuple[int, int], *, rect: bool = False
) -> tuple[np.ndarray, float, tuple[int, int]]:
    """`frame` resized into `size` (H, W) keeping its aspect and centred on grey padding.

    Returns the image, the scale and the (left, top) padding, to undo on the boxes. `rect`
    pads only to a multiple of STRIDE (Ultralytics' rect inference, for dynamic-size models).
    """
    h, w = frame.shape[:2]
    gain = min(size[0] / h, size[1] / w)
    new_w, new_h = round(w * gain), round(h * gain)
    dw, dh = size[1] - new_w, size[0] - new_h
    if rect:
        dw, dh = dw % STRIDE, dh % STRIDE
    if (new_w, new_h) != (w, h):
        frame = cv2.resize(frame, (new_w, new_h), interpolation=cv2.INTER_LINEAR)
    top, left = round(dh / 2 - 0.1), round(dw / 2 - 0.1)  # Ultralytics' rounding of odd pads
    image = cv2.copyMakeBorder(
        frame, top, dh - top, left, dw - left, cv2.BORDER_CONSTANT, value=(PAD_VALUE,) * 3
    )
    return image, gain, (left, top)


class OnnxDetector:
    """A YOLO ONNX export as a CropTrack detector: BGR frame -> (N, 6) x1,y1,x2,y2,score,cls.

    `conf` 0.25 and `iou` 0.7 are `yolo predict`'s defaults; `classes` keeps only those ids;
    `size` is the input side for a model with dynamic H, W (its own size where fixed). `names`
    ({id: name} from the model's metadata, or None) is what a sink can label classes with;
    `n_classes` is the class count of the output layout, so a class id the model cannot give
    (`classes=7` on a two-class model) is refused before the first frame.
    """

    def __init__(
        self,
        path: str | Path,
        *,
        conf: float = 0.25,
        iou: float = 0.7,
        classes: tuple[int, ...] | None = None,
        size: int | None = None,
        max_det: int = 300,
        layout: str = "auto",
        device: str = "auto",
        threads: int = 2,
    ) -> None:
        self.path = Path(path)
        self.conf, self.iou, self.max_det = conf, iou, max_det
        self.classes = np.asarray(classes, dtype=np.int64) if classes else None
        self.session = open_model(self.path, threads=threads, device=device)
        meta = self.session.get_modelmeta().custom_metadata_map
        self.names = parse_names(meta.get("names"))
        inputs = self.session.get_inputs()
        if len(inputs) != 1:
            raise InputError(self.path, f"expected a model with one input, it has {len(inputs)}")
        self._input = inputs[0]
        self._output = self.session.get_outputs()[0].name
        self.input_size, self.rect = self._input_size(size)
        self._dtype = np.float16 if "float16" in self._input.type else np.float32
        probe = self._run(np.zeros((1, 3, *self.input_size), dtype=self._dtype))
        try:
            self.layout = pick_layout(probe.shape, self._n_classes, layout)
        except ValueError as exc:
            raise InputError(self.path, str(exc)) from None
        self.n_classes = probe.shape[1] - 4 if self.layout == "v8" else probe.shape[2] - 5
        if self.classes is not None and self.classes.max() >= self.n_classes:
            raise ConfigError(
                f"--detector onnx:{self.path}: classes={','.join(map(str, classes or ()))} "
                f"asks for a class the model lacks; its classes: 0..{self.n_classes - 1}"
            )

    @property
    def _n_classes(self) -> int | None:
        return len(self.names) if self.names and max(self.names) == len(self.names) - 1 else None

    def _input_size(self, size: int | None) -> tuple[tuple[int, int], bool]:
        """(H, W) the frames are letterboxed to, and whether to pad only to the stride."""
        shape = list(self._input.shape)
        fixed = [isinstance(d, int) and d > 0 for d in shape]
        if len(shape) != 4 or (fixed[0] and shape[0] != 1) or (fixed[1] and shape[1] != 3):
            raise InputError(self.path, f"input has shape {shape}; expected (1, 3, H, W) images")
        if any(f and d > MAX_SIDE for f, d in zip(fixed[2:], shape[2:], strict=True)):
            raise InputError(
                self.path,
                f"input is fixed at {shape[2]}x{shape[3]}; sides above {MAX_SIDE} px are refused "
                "(export the model at a smaller imgsz)",
            )
        if fixed[2] and fixed[3]:
            if size is not None and (size, size) != tuple(shape[2:]):
                raise InputError(self.path, f"input is fixed at {shape[2]}x{shape[3]}, size={size}")
            return (shape[2], shape[3]), False
        side = math.ceil((size or DEFAULT_SIZE) / STRIDE) * STRIDE
        return (side, side), True

    def _run(self, blob: np.ndarray) -> np.ndarray:
        try:
            return self.session.run([self._output], {self._input.name: blob})[0]
        except ort_errors() as exc:
            raise InputError(
                self.path, f"model failed on {blob.shape} ({first_line(exc)})"
            ) from None

    def __call__(self, frame: np.ndarray) -> np.ndarray:
        image, gain, (left, top) = letterbox(frame, self.input_size, rect=self.rect)
        blob = cv2.dnn.blobFromImage(image, 1 / 255, swapRB=True).astype(self._dtype, copy=False)
        out = self._run(blob)
        boxes, scores, cls = self.decode(out)
        boxes = (boxes - (left, top, left, top)) / gain
        h, w = frame.shape[:2]
        np.clip(boxes, 0, (w, h, w, h), out=boxes)
        return np.column_stack([boxes, scores, cls])

    def decode(self, out: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Letterbox-space (K, 4) x1y1x2y2, scores and classes kept by threshold and NMS."""
        if self.layout == "v8" and out.ndim == 3 and out.shape[1] >= 5:
            rows = out[0].T
            class_scores = rows[:, 4:]
        elif self.layout == "v5" and out.ndim == 3 and out.shape[2] >= 6:
            rows = out[0]
            class_scores = rows[:, 5:] * rows[:, 4:5]
        else:
            raise InputError(self.path, f"output shape {out.shape} left the {self.layout} layout")
        cls = class_scores.argmax(axis=1)
        scores = class_scores[np.arange(len(cls)), cls]
        keep = scores > self.conf
        if self.classes is not None:
            keep &= np.isin(cls, self.classes)
        rows, scores, cls = rows[keep].astype(np.float64), scores[keep], cls[keep]
        xy, wh = rows[:, :2], rows[:, 2:4]
        boxes = np.column_stack([xy - wh / 2, xy + wh / 2])
        picked = cv2.dnn.NMSBoxesBatched(
            np.column_stack([boxes[:, :2], wh]),
            scores.astype(np.float32),
            cls.astype(np.int32),
            self.conf,
            self.iou,
        )
        idx = np.asarray(picked, dtype=np.intp).reshape(-1)[: self.max_det]
        return boxes[idx], scores[idx].astype(np.float64), cls[idx].astype(np.float64)


def from_spec(rest: str) -> OnnxDetector:
    """The detector for `--detector onnx:` + `rest` (PATH?options)."""
    path, options = parse_spec(rest)
    return OnnxDetector(path, **options)
