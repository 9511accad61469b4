"""Issue 25, "nothing silent" and "bounded models": crafted tiny files and options that used to
finish quietly with nothing (or blow up) now give one line, or a warning, or a right result.

Every crafted file is built here: ONNX graphs with onnx.helper, a legacy torch file by hand.
The bounded cases run under tracemalloc: a refusal must come before the allocation the file
asks for (5.9 GB, 1.6 GB, 24 GB before), so the peak is asserted to stay under a few MB.
"""

from __future__ import annotations

import json
import logging
import pickle
import re
import struct
import sys
import tracemalloc
from collections.abc import Callable
from pathlib import Path

import cv2
import numpy as np
import pytest

onnx = pytest.importorskip("onnx", reason="onnx is not installed")
pytest.importorskip("onnxruntime", reason="onnxruntime is not installed")

from onnx import TensorProto, helper, numpy_helper  # noqa: E402

from croptrack.appearance.cache import features_key  # noqa: E402
from croptrack.appearance.onnx_model import OnnxEmbedder  # noqa: E402
from croptrack.appearance.torch_weights import LEGACY_MAGIC, read_legacy_state_dict  # noqa: E402
from croptrack.data.perturb import MAX_FP_RATE, NoiseParams, perturb  # noqa: E402
from croptrack.data.synth import render_split  # noqa: E402
from croptrack.detectors import DetectorError, keep_classes, load_detector  # noqa: E402
from croptrack.errors import ConfigError, InputError  # noqa: E402
from croptrack.eval import evaluate  # noqa: E402
from croptrack.experiments.sequences import cached_features  # noqa: E402
from croptrack.io import SeqInfo, write_gt, write_results, write_seqinfo  # noqa: E402
from croptrack.io.mot import write_det  # noqa: E402
from croptrack.pipeline import TrackOptions, track_to_folder  # noqa: E402
from test_onnx_detector import save_graph, save_model  # noqa: E402 (pytest puts tests/ on sys.path)

MB = 1 << 20


def peak_bytes(fn: Callable[[], object], error: type[BaseException]) -> tuple[BaseException, int]:
    """The error `fn` raises and the peak memory traced while it ran (NumPy reports its
    allocations to tracemalloc, so an array the file asked for would show here)."""
    tracemalloc.start()
    try:
        with pytest.raises(error) as info:
            fn()
        return info.value, tracemalloc.get_traced_memory()[1]
    finally:
        tracemalloc.stop()


def one_line(exc: BaseException) -> str:
    text = str(exc)
    assert "\n" not in text, text
    return text


# --------------------------------------------------------------------------- crafted models


def _save(path: Path, nodes, inputs, outputs, initializer=(), names: str | None = None) -> Path:
    graph = helper.make_graph(nodes, "crafted", inputs, outputs, initializer=list(initializer))
    return save_graph(path, graph, names)


def yolo_model(path: Path, output: np.ndarray, size=(64, 64), names: str | None = None) -> Path:
    """A 'YOLO' whose output is `output` whatever the image, input (1, 3, *size): the ONNX
    detector tests' model, at a small input size."""
    return save_model(path, output, size=size, names=names)


def two_class_output() -> np.ndarray:
    """v8 layout (1, 4 + 2, 8): one box of class 0 at (10, 10, 20, 20) letterbox pixels."""
    out = np.zeros((1, 6, 8), np.float32)
    out[0, :4, 0] = 15, 15, 10, 10
    out[0, 4, 0] = 0.9
    return out


def embedder_model(path: Path, offset: float, size=(16, 8)) -> Path:
    """A Re-ID 'model': (N, 3, H, W) -> per-channel means + `offset` (N, 3); NaN gives NaN."""
    bias = numpy_helper.from_array(np.full(3, offset, np.float32), "bias")
    nodes = [
        helper.make_node("ReduceMean", ["images"], ["mean"], axes=[2, 3], keepdims=0),
        helper.make_node("Add", ["mean", "bias"], ["features"]),
    ]
    inputs = [helper.make_tensor_value_info("images", TensorProto.FLOAT, ["N", 3, *size])]
    outputs = [helper.make_tensor_value_info("features", TensorProto.FLOAT, ["N", 3])]
    return _save(path, nodes, inputs, outputs, [bias])


FRAME = np.full((48, 64, 3), 60, np.uint8)


# --------------------------------------------------------------------------- --classes


@pytest.mark.parametrize("names", ["{0: 'cotton', 1: 'weed'}", None], ids=["names", "bare"])
def test_classes_the_model_lacks_list_the_model_classes(tmp_path: Path, names) -> None:
    det = load_detector(f"onnx:{yolo_model(tmp_path / 'm.onnx', two_class_output(), names=names)}")
    listed = "0 (cotton), 1 (weed)" if names else "0, 1"
    with pytest.raises(ConfigError) as info:
        keep_classes(det, "0,7")
    assert one_line(info.value).endswith(f"m.onnx has no class 7; its classes: {listed}")
    assert keep_classes(det, "1").classes == (1,)
    with pytest.raises(ConfigError, match=r"classes=7 asks for a class the model lacks.*0\.\.1"):
        load_detector(f"onnx:{tmp_path / 'm.onnx'}?classes=7")


def plugin(tmp_path: Path, monkeypatch, source: str, name: str = "crafted_det") -> str:
    (tmp_path / f"{name}.py").write_text(source)
    monkeypatch.syspath_prepend(str(tmp_path))
    monkeypatch.delitem(sys.modules, name, raising=False)
    return name


def test_undeclared_plugin_classes_are_checked_on_the_output(
    tmp_path: Path, monkeypatch, caplog
) -> None:
    src = (
        "import numpy as np\n"
        "def detect(frame):\n"
        "    return np.array([[1, 1, 9, 9, 0.9, 0], [20, 20, 30, 30, 0.8, 1]])\n"
    )
    det = keep_classes(load_detector(f"{plugin(tmp_path, monkeypatch, src)}:detect"), "7")
    with caplog.at_level(logging.WARNING, logger="croptrack.detectors"):
        assert det(FRAME).shape == (0, 6) and det(FRAME).shape == (0, 6)
    (warning,) = [r.getMessage() for r in caplog.records]  # said once, not every frame
    assert "--classes 7: frame 1's 2 boxes" in warning and "other classes (0, 1)" in warning


# --------------------------------------------------------------------------- plug-ins


@pytest.mark.parametrize(
    ("name", "body"),
    [
        ("numpy_draw", "frame[:] = 255"),
        ("numpy_add", "frame += 1"),
        ("opencv_draw", "cv2.rectangle(frame, (0, 0), (9, 9), (255, 255, 255), -1)"),
    ],
)
def test_a_plugin_cannot_draw_on_the_frame(tmp_path: Path, monkeypatch, name, body) -> None:
    src = f"import cv2\ndef detect(frame):\n    {body}\n    return []\n"
    det = load_detector(f"{plugin(tmp_path, monkeypatch, src, name)}:detect")
    frame = FRAME.copy()
    with pytest.raises(DetectorError, match=rf"^{name}:detect failed on frame 1: it wrote into"):
        det(frame)
    assert (frame == 60).all() and frame.flags.writeable  # untouched, and still the caller's


def test_a_plugin_reading_the_frame_is_fine(tmp_path: Path, monkeypatch) -> None:
    src = "import numpy as np\ndef detect(frame):\n    return [[0, 0, 4, 4, frame.mean() / 100]]\n"
    det = load_detector(f"{plugin(tmp_path, monkeypatch, src, 'reading_det')}:detect")
    np.testing.assert_allclose(det(FRAME), [[0, 0, 4, 4, 0.6, 0]])


@pytest.mark.parametrize(
    ("spec", "match"),
    [
        (".mydet:detect", "expected module:callable with Python names"),
        ("my-det:detect", "expected module:callable with Python names"),
        ("os:path.join", "expected module:callable with Python names"),
        ("os:system", "os.system is a built-in function, not a detector"),
        ("builtins:print", "builtins.print is a built-in function, not a detector"),
    ],
)
def test_plugin_specs_that_are_not_python_names(spec: str, match: str) -> None:
    with pytest.raises(ConfigError, match=match) as info:
        load_detector(spec)
    assert one_line(info.value).startswith(f"--detector {spec!r}: ")


def test_plugin_boxes_beyond_the_tracker_bound_are_one_line(tmp_path: Path, monkeypatch) -> None:
    src = "def detect(frame):\n    return [[10, 10, 1e300, 60, 0.9, 0]]\n"
    det = load_detector(f"{plugin(tmp_path, monkeypatch, src, 'huge_det')}:detect")
    with pytest.raises(DetectorError, match=r"on frame 1 returned a box coordinate beyond \+-1e"):
        det(FRAME)


def test_a_plugin_that_fails_to_import_is_one_line(tmp_path: Path, monkeypatch) -> None:
    name = plugin(tmp_path, monkeypatch, "raise RuntimeError('no camera\\nsecond line')\n", "bad")
    with pytest.raises(ConfigError, match=r"importing it failed \(RuntimeError: no camera\)$"):
        load_detector(f"{name}:detect")


# --------------------------------------------------------------------------- bounded models


def test_a_huge_fixed_detector_input_is_refused_before_allocating(tmp_path: Path) -> None:
    path = yolo_model(tmp_path / "huge.onnx", two_class_output(), size=(20000, 20000))
    assert path.stat().st_size < 1000  # a few hundred bytes ask for a 4.8 GB blob
    exc, peak = peak_bytes(lambda: load_detector(f"onnx:{path}"), InputError)
    assert "input is fixed at 20000x20000; sides above 4096 px are refused" in one_line(exc)
    assert peak < 5 * MB


@pytest.mark.parametrize(
    ("query", "match"),
    [
        ("size=100000", r"size='100000': expected .* 1\.\.4096"),
        ("size=0", r"size='0'"),
        ("max_det=1000000000", r"max_det=.*1\.\.10000"),
        ("threads=100000", r"threads=.*1\.\.64"),
        ("conf=nan", r"conf='nan'"),
        ("iou=2", r"iou='2'"),
    ],
)
def test_detector_options_out_of_range(tmp_path: Path, query: str, match: str) -> None:
    path = yolo_model(tmp_path / "m.onnx", two_class_output())
    exc, peak = peak_bytes(lambda: load_detector(f"onnx:{path}?{query}"), ConfigError)
    assert re.search(match, one_line(exc)) and peak < 5 * MB


def test_a_huge_fixed_embedder_input_is_refused(tmp_path: Path) -> None:
    path = embedder_model(tmp_path / "huge.onnx", 0.0, size=(20000, 20000))
    exc, peak = peak_bytes(lambda: OnnxEmbedder(path, device="cpu"), InputError)
    assert "fixed at 20000x20000 (HxW); crop sides above 1024 px are refused" in one_line(exc)
    assert peak < 5 * MB


def test_nan_features_name_the_model(tmp_path: Path) -> None:
    path = embedder_model(tmp_path / "nan.onnx", float("nan"))
    with pytest.raises(InputError, match=r"has NaN or inf features for 1 of 1 crops") as info:
        OnnxEmbedder(path, device="cpu")  # the dry run at load time already sees them
    assert one_line(info.value).startswith(f"{path}: ")


def write_legacy(path: Path, storage: np.ndarray, size: tuple, stride: tuple) -> Path:
    """A legacy torch file of one tensor `w` of `size`/`stride` over float32 `storage`, by hand:
    the header pickles, then the state dict's pickle opcodes as torch writes them (GLOBAL
    torch.FloatStorage and torch._utils._rebuild_tensor_v2, the storage as a persistent id),
    the storage keys and the storage's bytes."""
    with open(path, "wb") as fh:
        for head in (LEGACY_MAGIC, 1001, {"little_endian": True}):
            pickle.dump(head, fh, protocol=2)
        fh.write(_state_pickle(storage.size, size, stride))
        pickle.dump(["0"], fh, protocol=2)
        fh.write(struct.pack("<q", storage.size) + storage.astype("<f4").tobytes())
    return path


def _state_pickle(numel: int, size: tuple, stride: tuple) -> bytes:
    """Protocol-2 opcodes of OrderedDict(w=_rebuild_tensor_v2(storage, 0, size, stride, ...))."""

    def ints(*values: int) -> bytes:
        return b"".join(b"J" + struct.pack("<i", v) for v in values)

    def text(value: str) -> bytes:
        return b"X" + struct.pack("<I", len(value)) + value.encode()

    ordered_dict = b"ccollections\nOrderedDict\n)R"
    storage = b"(" + text("storage") + b"ctorch\nFloatStorage\n" + text("0") + text("cpu")
    storage += ints(numel) + b"NtQ"  # (kind, type, key, location, numel, view): BINPERSID
    args = b"(" + storage + ints(0) + b"(" + ints(*size) + b"t(" + ints(*stride) + b"t"
    args += b"\x89" + ordered_dict + b"t"  # requires_grad False, no backward hooks
    tensor = b"ctorch._utils\n_rebuild_tensor_v2\n" + args + b"R"
    return b"\x80\x02" + ordered_dict + text("w") + tensor + b"s."


@pytest.mark.parametrize(
    ("elements", "size", "stride"),
    [(1, (20000, 20000), (0, 0)), (20000, (20000, 20000), (0, 1)), (1, (1, 1), (1, 1))],
    ids=["stride-0", "broadcast-row", "fits"],
)
def test_legacy_tensors_never_repeat_their_storage(tmp_path: Path, elements, size, stride) -> None:
    storage = np.full(elements, 2.5, np.float32)
    path = write_legacy(tmp_path / "w.pt", storage, size, stride)
    assert path.stat().st_size < 300 + 4 * elements  # 1.6 GB asked for by a 275-byte file
    if size == (1, 1):  # the same file with a shape its one element fills reads as it is
        np.testing.assert_array_equal(read_legacy_state_dict(path)["w"], [[2.5]])
        return
    exc, peak = peak_bytes(lambda: read_legacy_state_dict(path), InputError)
    assert f"repeats elements of its storage ({elements} elements)" in one_line(exc)
    assert peak < 5 * MB


def test_an_overlapping_view_of_a_full_storage_is_refused(tmp_path: Path) -> None:
    # 4 elements, shape (2, 2) with strides (1, 1): [[a, b], [b, c]], b twice, d never.
    path = write_legacy(tmp_path / "w.pt", np.arange(4, dtype=np.float32), (2, 2), (1, 1))
    with pytest.raises(InputError, match="repeats elements"):
        read_legacy_state_dict(path)
    path = write_legacy(tmp_path / "t.pt", np.arange(4, dtype=np.float32), (2, 2), (1, 2))
    np.testing.assert_array_equal(read_legacy_state_dict(path)["w"], [[0, 2], [1, 3]])


def test_nan_mobilenet_weights_name_the_tensor(tmp_path: Path, monkeypatch) -> None:
    from croptrack.appearance.mobilenet import load_model

    monkeypatch.setenv("CROPTRACK_CACHE", str(tmp_path / "cache"))
    path = write_legacy(tmp_path / "w.pt", np.array([1.0, np.nan], np.float32), (2,), (1,))
    with pytest.raises(InputError, match=r"w.pt: tensor 'w' holds NaN or inf$"):
        load_model(weights=path)


# --------------------------------------------------------------------------- perturb


def test_perturb_rates_are_bounded_by_the_input_rows() -> None:
    gt = np.array([[f, 1, 10, 10, 20, 20, 1, 1, 1] for f in range(1, 11)], dtype=float)
    exc, peak = peak_bytes(lambda: NoiseParams(fp_rate=1e6), ConfigError)
    assert one_line(exc) == "fp_rate must be in [0, 10], got 1000000.0" and peak < MB
    for name in ("centre_sigma", "scale_sigma"):
        with pytest.raises(ConfigError, match=rf"{name} must be in \[0, 1\]"):
            NoiseParams(**{name: 1e300})
    # the largest rate: 10 gt rows -> 10 kept + 100 false boxes (none under a pixel here)
    out = perturb(gt, NoiseParams(fp_rate=MAX_FP_RATE), width=640, height=480, seed=0)
    assert len(out) == 110


# --------------------------------------------------------------------------- eval


@pytest.fixture
def gt_dir(tmp_path: Path) -> Path:
    gt = np.array([[t, 1, 10, 10, 20, 20, 1, 1, 1] for t in range(1, 5)], dtype=float)
    for seq in ("field-a", "field-b"):
        write_gt(tmp_path / "gt" / seq / "gt" / "gt.txt", gt)
        write_seqinfo(tmp_path / "gt" / seq, SeqInfo(seq, 30.0, 4, 640, 480))
    return tmp_path / "gt"


def test_eval_with_results_matching_no_sequence_is_an_error(gt_dir: Path, tmp_path: Path) -> None:
    res = tmp_path / "res"
    write_results(res / "FIELD-A.txt", np.array([[1, 1, 10, 10, 20, 20, 1]]))
    write_results(res / "run.txt", np.array([[1, 1, 10, 10, 20, 20, 1]]))
    with pytest.raises(InputError) as info:
        evaluate(gt_dir, res)
    assert one_line(info.value) == (
        f"{res}: no result file matches a ground-truth sequence (its files: FIELD-A.txt, "
        "run.txt); expected <seq>.txt for field-a, field-b"
    )


def test_eval_names_the_unmatched_result_files(gt_dir: Path, tmp_path: Path, caplog) -> None:
    res = tmp_path / "res"
    rows = np.array([[t, 1, 10, 10, 20, 20, 1] for t in range(1, 5)], dtype=float)
    write_results(res / "field-a.txt", rows)
    write_results(res / "field_b.txt", rows)  # a typo: not scored, said
    with caplog.at_level(logging.WARNING, logger="croptrack.eval.metrics"):
        scores = evaluate(gt_dir, res)
    assert scores["field-a"]["MOTA"] == pytest.approx(100.0)
    assert scores["field-b"]["MOTA"] == pytest.approx(0.0)
    text = caplog.text
    assert "1 result files match no ground-truth sequence and are not scored: field_b.txt" in text
    assert "no result file, sequence field-b scored as an empty result" in text


@pytest.mark.parametrize("status", ["interrupted", "failed", "done"])
def test_eval_says_a_result_file_is_from_an_unfinished_run(
    gt_dir: Path, tmp_path: Path, caplog, status: str
) -> None:
    res = tmp_path / "res"
    for seq in ("field-a", "field-b"):
        write_results(res / f"{seq}.txt", np.array([[1, 1, 10, 10, 20, 20, 1]]))
    summary = {"outputs": ["field-a.txt", "summary.json"], "status": status}
    (res / "summary.json").write_text(json.dumps(summary))
    with caplog.at_level(logging.WARNING, logger="croptrack.eval.metrics"):
        evaluate(gt_dir, res)
    said = [r.getMessage() for r in caplog.records if "summary.json status" in r.getMessage()]
    if status == "done":
        assert said == []
    else:  # only the file that run wrote (field-b.txt is not in its outputs)
        article = "an" if status == "interrupted" else "a"
        assert said == [
            f"{res / 'field-a.txt'} is from {article} {status} run (summary.json status "
            f"{status}): partial results, scored as they are"
        ]


# --------------------------------------------------------------------------- feature cache


def test_the_feature_cache_keys_on_the_model_bytes(tmp_path: Path) -> None:
    (seq,) = render_split(
        "cotton", tmp_path / "d", n_sequences=1, seed=0, n_frames=3, width=96, height=64
    )
    model, cache = tmp_path / "model.onnx", tmp_path / "cache"
    embedder_model(model, 0.0)
    first, computed = cached_features(seq, f"onnx:{model}", cache)
    assert computed and cached_features(seq, f"onnx:{model}", cache)[1] is False  # reused
    embedder_model(model, 5.0)  # the same name, another model: its features, not the old ones
    second, computed = cached_features(seq, f"onnx:{model}", cache)
    assert computed and not np.allclose(first, second)
    det = seq / "det" / "det.txt"
    assert features_key(det, "hsv") != features_key(det, "hsv", {"crop_size": "64x64"})
    assert len(list(cache.iterdir())) == 2


# --------------------------------------------------------------------------- precomputed


def test_precomputed_features_are_used_without_images(tmp_path: Path) -> None:
    seq = tmp_path / "seq"
    det = np.array([[f, -1, 10, 10, 20, 20, 0.9, -1, -1, -1] for f in (1, 2)], dtype=float)
    write_det(seq / "det" / "det.txt", det)
    write_seqinfo(seq, SeqInfo("seq", 30.0, 2, 64, 48))
    np.save(seq / "det" / "det.npy", np.array([[3.0, 4.0], [0.0, 2.0]], np.float32))
    options = TrackOptions(embedder="precomputed", images=False, video=False, min_track_length=1)
    summary, stats, _ = track_to_folder(seq, tmp_path / "out", "run", options)
    assert summary["embedder"] == "precomputed" and stats.frames == 2
    np.save(seq / "det" / "det.npy", np.ones((3, 2), np.float32))  # read, so checked
    with pytest.raises(InputError, match="det.npy"):
        track_to_folder(seq, tmp_path / "out2", "run", options)


def test_opencv_refuses_to_draw_on_a_read_only_array() -> None:
    """The refusal the plug-in check recognises by its text ("readonly")."""
    frame = FRAME.copy()
    frame.flags.writeable = False
    with pytest.raises(cv2.error, match="readonly"):
        cv2.rectangle(frame, (0, 0), (4, 4), (0, 0, 0), -1)


# --------------------------------------------------------------------------- the CLI's one line


def test_cli_eval_and_perturb_refusals_are_one_line(gt_dir: Path, tmp_path: Path) -> None:
    from typer.testing import CliRunner

    from croptrack.cli import app

    res = tmp_path / "res"
    write_results(res / "other.txt", np.array([[1, 1, 10, 10, 20, 20, 1]]))
    got = CliRunner().invoke(app, ["eval", "--gt", str(gt_dir), "--results", str(res)])
    assert got.exit_code == 2 and got.output.count("\n") == 1, got.output
    assert "no result file matches a ground-truth sequence (its files: other.txt)" in got.output
    seq = gt_dir / "field-a"
    args = ["perturb", str(seq), "--level", "A", "--fp-rate", "1e6", "--out", str(tmp_path / "o")]
    got = CliRunner().invoke(app, args)
    assert got.exit_code == 2 and got.output == "error: fp_rate must be in [0, 10], got 1000000.0\n"
    assert not (tmp_path / "o").exists()


@pytest.mark.parametrize(
    ("option", "target", "problem"),
    [
        ("--json", "gt/field-a/gt/gt.txt", "is an input of eval (inside"),
        ("--csv", "res/field-a.txt", "is an input of eval (a file of"),
        ("--counts", "gt/field-a/seqinfo.ini", "is an input of eval (inside"),
        ("--json", "res", "is a folder, not a file"),
        ("--json", "res/field-a.txt/scores.json", "lies below"),
    ],
)
def test_cli_eval_never_writes_over_an_input(
    gt_dir: Path, tmp_path: Path, option: str, target: str, problem: str
) -> None:
    from typer.testing import CliRunner

    from croptrack.cli import app

    res = tmp_path / "res"
    write_results(res / "field-a.txt", np.array([[1, 1, 10, 10, 20, 20, 1]]))
    files = {p: p.read_bytes() for p in tmp_path.rglob("*") if p.is_file()}
    args = ["eval", "--gt", str(gt_dir), "--results", str(res), option, str(tmp_path / target)]
    got = CliRunner().invoke(app, args)
    assert got.exit_code == 2 and got.output.count("\n") == 1, got.output
    assert problem in got.output
    assert {p: p.read_bytes() for p in tmp_path.rglob("*") if p.is_file()} == files
    both = ["--json", str(tmp_path / "s.json"), "--csv", str(tmp_path / "s.json")]
    got = CliRunner().invoke(app, [*args[:5], *both])
    assert got.exit_code == 2 and "is also the --json file" in got.output
