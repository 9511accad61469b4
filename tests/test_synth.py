"""Rendered benchmark: files, ground-truth consistency, determinism, identity signal, CLI."""

from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np
import pytest
from typer.testing import CliRunner

from croptrack.cli import app
from croptrack.data.synth import SynthConfig, render_sequence, render_split
from croptrack.errors import ConfigError
from croptrack.io.mot import read_det, read_gt, read_seqinfo

TINY = {"width": 320, "height": 192, "n_frames": 40}


@pytest.fixture(scope="module")
def sequences(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Path]:
    out = tmp_path_factory.mktemp("synth")
    return {
        "cotton": render_sequence("cotton", out, name="cotton", seed=1, difficulty=1.0, **TINY),
        "grapes": render_sequence("grapes", out, name="grapes", seed=1, difficulty=0.7, **TINY),
    }


def _runs(frames: np.ndarray) -> int:
    """Number of runs of consecutive frames."""
    f = np.sort(frames)
    return 1 + int(np.count_nonzero(np.diff(f) > 1))


@pytest.mark.parametrize("preset", ["cotton", "grapes"])
def test_sequence_files_and_shapes(sequences: dict[str, Path], preset: str) -> None:
    seq = sequences[preset]
    info = read_seqinfo(seq)
    assert (info.width, info.height, info.seq_length, info.frame_rate) == (320, 192, 40, 30)
    images = sorted((seq / "img1").glob("*.jpg"))
    assert len(images) == info.seq_length
    assert images[0].name == "000001.jpg"
    assert cv2.imread(str(images[-1])).shape == (info.height, info.width, 3)
    gt = read_gt(seq / "gt" / "gt.txt")
    det = read_det(seq / "det" / "det.txt")
    assert len(gt) > 5 * info.seq_length and gt[:, 0].max() <= info.seq_length
    assert abs(len(det) - len(gt)) <= 0.02 * len(gt)  # level B: jitter only
    assert (det[:, 6] > 0).all() and (det[:, 6] <= 1).all()


@pytest.mark.parametrize("preset", ["cotton", "grapes"])
def test_ground_truth_is_consistent(sequences: dict[str, Path], preset: str) -> None:
    gt = read_gt(sequences[preset] / "gt" / "gt.txt")
    x, y, w, h = gt[:, 2], gt[:, 3], gt[:, 4], gt[:, 5]
    assert (x >= 0).all() and (y >= 0).all() and (x + w <= 320).all() and (y + h <= 192).all()
    assert (w > 0).all() and (h > 0).all()
    assert ((gt[:, 8] >= 0.25) & (gt[:, 8] <= 1)).all()
    ids, counts = np.unique(gt[:, 1], return_counts=True)
    assert ids.tolist() == list(range(1, len(ids) + 1))  # numbered by first appearance
    assert counts.mean() > 10  # identities persist over many frames
    runs = np.array([_runs(gt[gt[:, 1] == i, 0]) for i in ids])
    assert (runs <= 3).mean() > 0.9  # each id is a few runs of consecutive frames, not scattered


def test_cotton_has_full_occlusion_gaps(sequences: dict[str, Path]) -> None:
    gt = read_gt(sequences["cotton"] / "gt" / "gt.txt")
    runs = np.array([_runs(gt[gt[:, 1] == i, 0]) for i in np.unique(gt[:, 1])])
    assert (runs > 1).sum() >= 1
    assert (gt[:, 8] < 0.6).any()  # and partial occlusion


def test_deterministic_by_seed(tmp_path: Path) -> None:
    args = {"width": 160, "height": 96, "n_frames": 8}
    a = render_sequence("grapes", tmp_path / "a", name="s", seed=3, **args)
    b = render_sequence("grapes", tmp_path / "b", name="s", seed=3, **args)
    c = render_sequence("grapes", tmp_path / "c", name="s", seed=4, **args)
    for rel in ("gt/gt.txt", "det/det.txt", "seqinfo.ini"):
        assert (a / rel).read_bytes() == (b / rel).read_bytes()
    first = "img1/000001.jpg"
    np.testing.assert_array_equal(cv2.imread(str(a / first)), cv2.imread(str(b / first)))
    assert (a / "gt/gt.txt").read_bytes() != (c / "gt/gt.txt").read_bytes()
    assert not np.array_equal(cv2.imread(str(a / first)), cv2.imread(str(c / first)))


def test_images_false_gives_the_same_annotations(tmp_path: Path) -> None:
    args = {"width": 160, "height": 96, "n_frames": 8, "seed": 2, "name": "s"}
    a = render_sequence("cotton", tmp_path / "a", **args)
    b = render_sequence("cotton", tmp_path / "b", images=False, **args)
    assert (a / "gt/gt.txt").read_bytes() == (b / "gt/gt.txt").read_bytes()
    assert not (b / "img1").exists()


def _hist(img: np.ndarray, box: np.ndarray) -> np.ndarray:
    x, y, w, h = box.astype(int)
    crop = cv2.cvtColor(img[y : y + h, x : x + w], cv2.COLOR_BGR2HSV)
    hist = cv2.calcHist([crop], [0, 1, 2], None, [8, 6, 6], [0, 180, 0, 256, 0, 256]).ravel()
    return hist / max(hist.sum(), 1)


@pytest.mark.parametrize("preset", ["cotton", "grapes"])
def test_appearance_carries_identity(sequences: dict[str, Path], preset: str) -> None:
    seq = sequences[preset]
    gt = read_gt(seq / "gt" / "gt.txt")
    gt = gt[(gt[:, 8] > 0.9) & (gt[:, 4] >= 8) & (gt[:, 5] >= 8)]
    same, other = [], []
    for f in range(1, 36, 5):
        a, b = gt[gt[:, 0] == f], gt[gt[:, 0] == f + 5]
        img_a = cv2.imread(str(seq / "img1" / f"{f:06d}.jpg"))
        img_b = cv2.imread(str(seq / "img1" / f"{f + 5:06d}.jpg"))
        ha = {int(r[1]): _hist(img_a, r[2:6]) for r in a}
        hb = {int(r[1]): _hist(img_b, r[2:6]) for r in b}
        same += [np.abs(ha[k] - hb[k]).sum() for k in ha.keys() & hb.keys()]
        keys = list(ha)
        other += [np.abs(ha[i] - ha[j]).sum() for i in keys for j in keys if i < j]
    assert len(same) > 10 and len(other) > 10
    assert np.mean(same) < np.mean(other)


def test_split_names_and_frame_rates(tmp_path: Path) -> None:
    paths = render_split(
        "grapes", tmp_path, n_sequences=2, seed=0, width=160, height=96, n_frames=3, images=False
    )
    assert [p.name for p in paths] == ["grapes-00", "grapes-01"]
    assert [read_seqinfo(p).frame_rate for p in paths] == [30, 10]
    assert (paths[0] / "gt/gt.txt").read_bytes() != (paths[1] / "gt/gt.txt").read_bytes()


@pytest.mark.parametrize(
    "kwargs",
    [
        {"preset": "wheat"},
        {"preset": "cotton", "difficulty": 1.5},
        {"preset": "cotton", "width": 8},
        {"preset": "grapes", "fps": 0},
        {"preset": "grapes", "density": -1},
        {"preset": "grapes", "noise": "Z"},
        {"preset": "cotton", "n_frames": 0},
    ],
)
def test_bad_config_raises(kwargs: dict) -> None:
    with pytest.raises(ConfigError):
        SynthConfig(**kwargs)


def test_cli_synth_and_perturb(tmp_path: Path) -> None:
    runner = CliRunner()
    res = runner.invoke(
        app,
        [
            "synth",
            "cotton",
            "--out",
            str(tmp_path),
            "--frames",
            "10",
            "--width",
            "160",
            "--height",
            "96",
        ],
    )
    assert res.exit_code == 0, res.output
    seq = tmp_path / "cotton-00"
    assert len(list((seq / "img1").glob("*.jpg"))) == 10
    gt = read_gt(seq / "gt" / "gt.txt")

    out = tmp_path / "noisy"
    res = runner.invoke(
        app, ["perturb", str(seq), "--level", "A", "--seed", "1", "--out", str(out)]
    )
    assert res.exit_code == 0, res.output
    det = read_det(out / "det" / "det.txt")
    assert abs(len(det) - len(gt)) <= 0.05 * len(gt) + 2  # -20 % misses, +20 % false boxes
    assert read_seqinfo(out).seq_length == 10

    res = runner.invoke(app, ["perturb", str(seq), "--level", "D", "--fn-rate", "0.5"])
    assert res.exit_code == 0, res.output
    assert len(read_det(seq / "det" / "det.txt")) == len(gt) - round(0.5 * len(gt))


def test_cli_errors_are_one_line(tmp_path: Path) -> None:
    runner = CliRunner()
    res = runner.invoke(app, ["synth", "wheat", "--out", str(tmp_path)])
    assert res.exit_code == 2
    assert res.output.strip().count("\n") == 0 and "unknown preset 'wheat'" in res.output
    res = runner.invoke(app, ["perturb", str(tmp_path), "--level", "B", "--ln-prob", "2"])
    assert res.exit_code == 2 and "ln_prob" in res.output
    res = runner.invoke(app, ["perturb", str(tmp_path / "missing"), "--level", "B"])
    assert res.exit_code == 2 and res.output.startswith("error:")
