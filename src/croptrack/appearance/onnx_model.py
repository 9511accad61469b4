"""onnxruntime sessions, and `onnx:PATH`: any user ONNX Re-ID model (OSNet, PHA, ...).

A robot without a network can still run the paper's kind of Re-ID model if someone exports it
to ONNX; input size, normalisation, channel order and output name are options because exports
differ. Sessions use the CUDA provider when onnxruntime offers it, else the CPU.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from croptrack.appearance.base import CropEmbedder, parse_size
from croptrack.errors import ConfigError, InputError

DEVICES = ("auto", "cpu", "cuda")
IMAGENET_MEAN = (0.485, 0.456, 0.406)
IMAGENET_STD = (0.229, 0.224, 0.225)
DEFAULT_CROP = (256, 128)  # for models whose input size is not fixed: the usual Re-ID size
MAX_CROP_SIDE = 1024  # as parse_size allows: a fixed 20000 x 20000 input is refused unallocated


def import_onnxruntime() -> Any:
    """The onnxruntime module, or a ConfigError that says how to get it."""
    try:
        import onnxruntime
    except ImportError:
        raise ConfigError(
            "this embedder needs onnxruntime (pip install onnxruntime); "
            "--embedder hsv works without it"
        ) from None
    return onnxruntime


def providers(device: str = "auto") -> list[str]:
    """Execution providers for `device`: CUDA first where onnxruntime has it, else the CPU."""
    if device not in DEVICES:
        raise ConfigError(f"device must be one of {', '.join(DEVICES)}, got {device!r}")
    ort = import_onnxruntime()
    has_cuda = "CUDAExecutionProvider" in ort.get_available_providers()
    if device == "cuda" and not has_cuda:
        raise ConfigError("device 'cuda' asked for, but onnxruntime has no CUDA provider here")
    if device != "cpu" and has_cuda:
        return ["CUDAExecutionProvider", "CPUExecutionProvider"]
    return ["CPUExecutionProvider"]


def ort_errors() -> tuple[type[BaseException], ...]:
    """onnxruntime's error types (pybind11 classes with no common base) plus RuntimeError."""
    state = import_onnxruntime().capi.onnxruntime_pybind11_state
    found = [v for v in vars(state).values() if isinstance(v, type) and issubclass(v, Exception)]
    return (RuntimeError, *found)


def make_session(model: bytes | str | Path, *, threads: int = 2, device: str = "auto") -> Any:
    """An InferenceSession with `threads` intra-op threads (sequential ops; one batch a frame;
    idle threads do not spin).

    Raises onnxruntime's own errors for an unreadable model; callers turn them into InputError.
    """
    if not (isinstance(threads, int) and threads >= 1):
        raise ConfigError(f"threads must be an integer >= 1, got {threads!r}")
    ort = import_onnxruntime()
    opts = ort.SessionOptions()
    opts.intra_op_num_threads = threads
    opts.inter_op_num_threads = 1
    opts.execution_mode = ort.ExecutionMode.ORT_SEQUENTIAL
    opts.graph_optimization_level = ort.GraphOptimizationLevel.ORT_ENABLE_ALL
    opts.log_severity_level = 3  # errors only: provider fallbacks are not the user's problem
    # Idle intra-op threads sleep instead of spinning: in the pipeline the other cores decode,
    # track and encode, and a spinning thread takes their time (same results either way).
    opts.add_session_config_entry("session.intra_op.allow_spinning", "0")
    source = str(model) if isinstance(model, Path) else model
    return ort.InferenceSession(source, sess_options=opts, providers=providers(device))


def open_model(path: Path, *, threads: int = 2, device: str = "auto") -> Any:
    """`make_session` on a model file, a missing or unreadable one being an InputError."""
    if not path.is_file():
        raise InputError(path, "ONNX model file not found")
    try:
        return make_session(path, threads=threads, device=device)
    except ort_errors() as exc:
        raise InputError(path, f"not a readable ONNX model ({first_line(exc)})") from None


def _triple(name: str, value: tuple[float, ...] | list[float]) -> np.ndarray:
    arr = np.asarray(value, dtype=np.float32).ravel()
    if arr.shape != (3,) or not np.isfinite(arr).all():
        raise ConfigError(f"onnx embedder: {name} must be three numbers, got {value!r}")
    return arr


class OnnxEmbedder(CropEmbedder):
    """A user's ONNX model taking (N, 3, H, W) float images and giving (N, D) features.

    Crops are resized to the model's fixed input size (or `crop_size` where it is dynamic),
    scaled to 0..1, normalised by `mean`/`std` and given in RGB unless `rgb=False`. A 4-D
    output (N, C, h, w) is average-pooled to (N, C).
    """

    def __init__(
        self,
        path: str | Path,
        *,
        crop_size: tuple[int, int] | str | None = None,
        mean: tuple[float, ...] = IMAGENET_MEAN,
        std: tuple[float, ...] = IMAGENET_STD,
        rgb: bool = True,
        output: str | None = None,
        threads: int = 2,
        device: str = "auto",
    ) -> None:
        if not str(path).strip():  # `onnx:` with nothing after it
            raise ConfigError("embedder 'onnx:PATH' needs the path of an ONNX model after 'onnx:'")
        self.path = Path(path)
        self.mean, self.std = _triple("mean", mean), _triple("std", std)
        if (self.std <= 0).any():
            raise ConfigError(f"onnx embedder: std must be positive, got {std!r}")
        self.rgb = bool(rgb)
        self.session = open_model(self.path, threads=threads, device=device)
        self._input, self.batch_fixed, fixed_size = self._check_input()
        if fixed_size is not None and crop_size is not None:
            if parse_size(crop_size, DEFAULT_CROP) != fixed_size:
                raise InputError(
                    self.path,
                    f"model input is fixed at {fixed_size[0]}x{fixed_size[1]} (HxW), "
                    f"crop size {crop_size} asked for",
                )
        self.crop_size = fixed_size or parse_size(crop_size, DEFAULT_CROP)
        names = [o.name for o in self.session.get_outputs()]
        if output is not None and output not in names:
            raise InputError(
                self.path, f"model has no output {output!r}; outputs: {', '.join(names)}"
            )
        self.output = output or names[0]
        # One dry run fixes the feature size and catches shape errors before the first frame.
        probe = self.embed_crops(np.zeros((1, *self.crop_size, 3), dtype=np.uint8))
        self.dim = probe.shape[1]

    def _check_input(self) -> tuple[Any, bool, tuple[int, int] | None]:
        inputs = self.session.get_inputs()
        if len(inputs) != 1:
            raise InputError(self.path, f"expected a model with one input, it has {len(inputs)}")
        inp = inputs[0]
        shape = list(inp.shape)
        if len(shape) != 4 or (isinstance(shape[1], int) and shape[1] != 3):
            raise InputError(
                self.path, f"input {inp.name!r} has shape {shape}; expected (N, 3, H, W) images"
            )
        if "float" not in inp.type:
            raise InputError(self.path, f"input {inp.name!r} is {inp.type}; expected float")
        batch_fixed = isinstance(shape[0], int)
        if batch_fixed and shape[0] != 1:
            raise InputError(self.path, f"input batch is fixed at {shape[0]}; expected 1 or N")
        h, w = shape[2], shape[3]
        fixed = (h, w) if isinstance(h, int) and isinstance(w, int) and h > 0 and w > 0 else None
        if fixed is not None and max(fixed) > MAX_CROP_SIDE:
            raise InputError(
                self.path,
                f"input is fixed at {h}x{w} (HxW); crop sides above {MAX_CROP_SIDE} px are refused",
            )
        return inp, batch_fixed, fixed

    def embed_crops(self, crops: np.ndarray) -> np.ndarray:
        """(M, D) model outputs for (M, h, w, 3) BGR uint8 crops."""
        x = crops[..., ::-1] if self.rgb else crops  # mean/std are in the model's channel order
        x = (x.astype(np.float32) * np.float32(1 / 255) - self.mean) / self.std
        x = np.ascontiguousarray(x.transpose(0, 3, 1, 2))
        dtype = np.float16 if "float16" in self._input.type else np.float32
        x = x.astype(dtype, copy=False)
        chunks = np.split(x, len(x)) if self.batch_fixed else [x]
        try:
            outs = [self.session.run([self.output], {self._input.name: c})[0] for c in chunks]
        except ort_errors() as exc:
            raise InputError(
                self.path,
                f"model failed on {x.shape[0]} crops of shape {x.shape[1:]} ({first_line(exc)})",
            ) from None
        out = np.concatenate(outs).astype(np.float32)
        if out.ndim == 4:
            out = out.mean(axis=(2, 3))
        if out.ndim != 2 or out.shape[0] != x.shape[0]:
            raise InputError(
                self.path, f"output {self.output!r} has shape {out.shape}; expected (N, D)"
            )
        if not np.isfinite(out).all():  # a NaN feature would reach the tracker's cost matrices
            bad = int((~np.isfinite(out).all(axis=1)).sum())
            raise InputError(
                self.path,
                f"output {self.output!r} has NaN or inf features for {bad} of "
                f"{len(out)} crops; check the model (and its mean/std options)",
            )
        return out


def first_line(exc: BaseException) -> str:
    """`exc`'s first line (at most 300 characters), for a one-line error message."""
    text = str(exc).strip().splitlines()
    return text[0][:300] if text else type(exc).__name__
