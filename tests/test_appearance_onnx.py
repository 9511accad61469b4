"""`onnx:PATH`: user ONNX Re-ID models, and their model-file errors."""

import numpy as np
import pytest

onnx = pytest.importorskip("onnx", reason="onnx is not installed")
pytest.importorskip("onnxruntime", reason="onnxruntime is not installed")

from onnx import TensorProto, helper  # noqa: E402

from croptrack.appearance import get_embedder  # noqa: E402
from croptrack.appearance.onnx_model import OnnxEmbedder, providers  # noqa: E402
from croptrack.errors import ConfigError, InputError  # noqa: E402


def save_model(path, input_shape, *, pool=True, input_type=TensorProto.FLOAT):
    """A tiny 'Re-ID model': global average pool of the image -> (N, 3) or (N, 3, 1, 1)."""
    nodes = [
        helper.make_node("Cast", ["images"], ["floats"], to=TensorProto.FLOAT),
        helper.make_node("GlobalAveragePool", ["floats"], ["pooled"]),
    ]
    out_shape = [input_shape[0], 3, 1, 1]
    if pool:
        nodes.append(helper.make_node("Flatten", ["pooled"], ["embedding"], axis=1))
        out_shape = [input_shape[0], 3]
    else:
        nodes.append(helper.make_node("Identity", ["pooled"], ["embedding"]))
    graph = helper.make_graph(
        nodes,
        "tiny",
        [helper.make_tensor_value_info("images", input_type, input_shape)],
        [helper.make_tensor_value_info("embedding", TensorProto.FLOAT, out_shape)],
    )
    model = helper.make_model(graph, opset_imports=[helper.make_opsetid("", 17)])
    model.ir_version = 8
    onnx.save(model, str(path))
    return path


def frame_and_boxes():
    frame = np.zeros((60, 80, 3), dtype=np.uint8)
    frame[:, :40] = (255, 0, 0)  # blue (BGR) left half
    frame[:, 40:] = (0, 0, 255)  # red right half
    return frame, np.array([[0, 0, 40, 60], [40, 0, 80, 60], [100, 100, 120, 120]], float)


def test_fixed_size_model_reads_its_input_size_and_normalises(tmp_path):
    path = save_model(tmp_path / "m.onnx", ["N", 3, 32, 16])
    emb = get_embedder(f"onnx:{path}", mean=(0, 0, 0), std=(1, 1, 1))
    assert emb.crop_size == (32, 16) and emb.dim == 3
    frame, boxes = frame_and_boxes()
    out = emb.embed(frame, boxes)
    assert out.shape == (3, 3) and out.dtype == np.float32
    # RGB order by default: the blue crop is (0, 0, 1), the red one (1, 0, 0); outside -> 0.
    np.testing.assert_allclose(out[:2], [[0, 0, 1], [1, 0, 0]], atol=1e-6)
    assert not out[2].any()
    bgr = get_embedder(f"onnx:{path}", mean=(0, 0, 0), std=(1, 1, 1), rgb=False)
    np.testing.assert_allclose(bgr.embed(frame, boxes[:1]), [[1, 0, 0]], atol=1e-6)


def test_dynamic_model_fixed_batch_and_4d_output(tmp_path):
    path = save_model(tmp_path / "dyn.onnx", [1, 3, "H", "W"], pool=False)
    emb = OnnxEmbedder(path, crop_size="40x20", threads=1)
    assert emb.crop_size == (40, 20) and emb.batch_fixed
    frame, boxes = frame_and_boxes()
    out = emb.embed(frame, boxes)  # three crops through a batch-1 model, (N, C, 1, 1) pooled
    assert out.shape == (3, 3)
    np.testing.assert_allclose(np.linalg.norm(out[:2], axis=1), 1.0, rtol=1e-5)
    np.testing.assert_array_equal(out, emb.embed(frame, boxes))


def test_model_file_errors(tmp_path):
    with pytest.raises(InputError, match="ONNX model file not found"):
        OnnxEmbedder(tmp_path / "none.onnx")
    corrupt = tmp_path / "corrupt.onnx"
    corrupt.write_bytes(b"\x08\x07garbage" * 10)
    with pytest.raises(InputError, match="not a readable ONNX model"):
        OnnxEmbedder(corrupt)
    good = save_model(tmp_path / "good.onnx", ["N", 3, 32, 16])
    truncated = tmp_path / "truncated.onnx"
    truncated.write_bytes(good.read_bytes()[:40])
    with pytest.raises(InputError, match="not a readable ONNX model"):
        OnnxEmbedder(truncated)


def test_wrong_input_shapes_and_options(tmp_path):
    flat = save_model(tmp_path / "flat.onnx", ["N", 3, 32, 16])
    with pytest.raises(InputError, match=r"fixed at 32x16 .* crop size 64x64"):
        OnnxEmbedder(flat, crop_size="64x64")
    with pytest.raises(InputError, match="has no output 'feat'; outputs: embedding"):
        OnnxEmbedder(flat, output="feat")
    gray = save_model(tmp_path / "gray.onnx", ["N", 1, 32, 16])
    with pytest.raises(InputError, match=r"expected \(N, 3, H, W\) images"):
        OnnxEmbedder(gray)
    ints = save_model(tmp_path / "ints.onnx", ["N", 3, 32, 16], input_type=TensorProto.INT32)
    with pytest.raises(InputError, match="expected float"):
        OnnxEmbedder(ints)
    batch4 = save_model(tmp_path / "b4.onnx", [4, 3, 32, 16])
    with pytest.raises(InputError, match="batch is fixed at 4"):
        OnnxEmbedder(batch4)
    with pytest.raises(ConfigError, match="std must be positive"):
        OnnxEmbedder(flat, std=(1, 0, 1))
    with pytest.raises(ConfigError, match="three numbers"):
        OnnxEmbedder(flat, mean=(0.5, 0.5))
    with pytest.raises(ConfigError, match="threads"):
        OnnxEmbedder(flat, threads=0)


def test_providers_prefer_cuda_only_where_offered():
    import onnxruntime as ort

    assert providers("cpu") == ["CPUExecutionProvider"]
    if "CUDAExecutionProvider" in ort.get_available_providers():
        assert providers("auto")[0] == "CUDAExecutionProvider"
    else:
        assert providers("auto") == ["CPUExecutionProvider"]
        with pytest.raises(ConfigError, match="no CUDA provider"):
            providers("cuda")
    with pytest.raises(ConfigError, match="device must be one of"):
        providers("tpu")


def test_model_that_fails_on_the_crop_size_is_reported_at_load(tmp_path):
    """Dynamic H, W in the signature but a layer that only fits 32x16: caught by the dry run."""
    weight = helper.make_tensor("w", TensorProto.FLOAT, [3 * 32 * 16, 4], [0.01] * (1536 * 4))
    graph = helper.make_graph(
        [
            helper.make_node("Flatten", ["images"], ["flat"], axis=1),
            helper.make_node("MatMul", ["flat", "w"], ["embedding"]),
        ],
        "fixed-inside",
        [helper.make_tensor_value_info("images", TensorProto.FLOAT, ["N", 3, "H", "W"])],
        [helper.make_tensor_value_info("embedding", TensorProto.FLOAT, ["N", 4])],
        initializer=[weight],
    )
    model = helper.make_model(graph, opset_imports=[helper.make_opsetid("", 17)])
    model.ir_version = 8
    path = tmp_path / "inner.onnx"
    onnx.save(model, str(path))
    with pytest.raises(InputError, match=r"model failed on 1 crops of shape \(3, 256, 128\)"):
        OnnxEmbedder(path)
    assert OnnxEmbedder(path, crop_size="32x16").dim == 4
