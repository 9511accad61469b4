"""Rendered benchmark: files, ground-truth consistency, determinism, identity signal, CLI,
camera modes, frame steps and the true camera motion (camera.txt)."""

from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np
import pytest
from typer.testing import CliRunner

from croptrack.cli import app
from croptrack.data.synth import (
    SynthConfig,
    read_camera_motion,
    render_sequence,
    render_split,
    write_camera_motion,
)
from croptrack.data.synth.camera import Shot, drone_path, robot_path
from croptrack.errors import ConfigError, InputError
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
        {"preset": "cotton", "camera": "plane"},
        {"preset": "cotton", "frame_step": 0},
        {"preset": "cotton", "frame_step": 2.0},
        {"preset": "cotton", "n_frames": 60_000, "frame_step": 2},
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

    # in place: synth's det.txt (its record lists it) is replaced with --overwrite only
    res = runner.invoke(app, ["perturb", str(seq), "--level", "D", "--fn-rate", "0.5"])
    assert res.exit_code == 2 and "--overwrite" in res.output
    args = ["perturb", str(seq), "--level", "D", "--fn-rate", "0.5", "--overwrite"]
    res = runner.invoke(app, args)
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


# --------------------------------------------------------------------------- moving cameras


def _centres(gt: np.ndarray) -> np.ndarray:
    return gt[:, 2:4] + gt[:, 4:6] / 2


def _warp(h: np.ndarray, pts: np.ndarray) -> np.ndarray:
    p = np.column_stack([pts, np.ones(len(pts))]) @ h.T
    return p[:, :2] / p[:, 2:3]


@pytest.mark.parametrize(("camera", "step"), [("row", 1), ("robot", 4), ("drone", 1)])
def test_camera_motion_moves_static_objects(tmp_path: Path, camera: str, step: int) -> None:
    # cotton at difficulty 0: bolls lie on the row plane and do not sway, so the plane's
    # homography must carry each box centre to the next frame's. Error budget: anchors are
    # rounded to whole pixels (<= 0.5 px per axis per frame, so <= 1 px per axis between two
    # frames: 1.41 px) plus up to ~0.5 px when a sprite is re-drawn at its next scale or turn
    # step; boxes cut by the image border are left out (their centres move with the cut).
    w, h = 320, 192
    seq = render_sequence(
        "cotton",
        tmp_path,
        name="s",
        seed=4,
        width=w,
        height=h,
        n_frames=16,
        difficulty=0.0,
        camera=camera,
        frame_step=step,
        images=False,
    )
    gt = read_gt(seq / "gt/gt.txt")
    motion = read_camera_motion(seq)
    assert sorted(motion) == list(range(1, 17))
    np.testing.assert_array_equal(motion[1], np.eye(3))
    inner = (gt[:, 2] > 0) & (gt[:, 3] > 0) & (gt[:, 2] + gt[:, 4] < w) & (gt[:, 3] + gt[:, 5] < h)
    gt = gt[inner]
    err, still = [], []
    for f in range(2, 17):
        a, b = gt[gt[:, 0] == f - 1], gt[gt[:, 0] == f]
        _, ia, ib = np.intersect1d(a[:, 1], b[:, 1], return_indices=True)
        pa, pb = _centres(a[ia]), _centres(b[ib])
        err.append(np.linalg.norm(_warp(motion[f], pa) - pb, axis=1))
        still.append(np.linalg.norm(pa - pb, axis=1))
    err, still = np.concatenate(err), np.concatenate(still)
    assert len(err) > 200
    assert np.median(still) >= 1.5  # the camera moves: the identity would fail the next line
    assert np.median(err) <= 0.75 and err.max() <= 2.0
    assert np.mean(err) < 0.4 * np.mean(still)


@pytest.mark.parametrize(
    ("preset", "camera", "step"),
    [
        ("cotton", "robot", 6),
        ("cotton", "drone", 2),
        ("grapes", "row", 4),
        ("grapes", "robot", 6),
        ("grapes", "drone", 2),
    ],
)
def test_camera_modes_render_and_background_follows_motion(
    tmp_path: Path, preset: str, camera: str, step: int
) -> None:
    # warping frame t-1 by camera.txt's homography must line its background up with frame t:
    # what remains is sensor noise, JPEG, lighting drift and the foreground leaves (parallax),
    # well under the difference of the unwarped frames. Steps make the robot leave its start.
    w, h, n = 160, 96, 5
    seq = render_sequence(
        preset,
        tmp_path,
        name="s",
        seed=5,
        width=w,
        height=h,
        n_frames=n,
        camera=camera,
        frame_step=step,
    )
    assert len(read_gt(seq / "gt/gt.txt")) > 0
    motion = read_camera_motion(seq / "camera.txt")
    assert len(motion) == n
    frames = [
        cv2.imread(str(seq / "img1" / f"{f:06d}.jpg")).astype(np.float32) for f in range(1, n + 1)
    ]
    warped, plain = [], []
    for f in range(2, n + 1):
        a, b = frames[f - 2], frames[f - 1]
        inside = cv2.warpPerspective(np.ones((h, w), np.float32), motion[f], (w, h)) > 0.999
        warped.append(np.abs(cv2.warpPerspective(a, motion[f], (w, h)) - b)[inside].mean())
        plain.append(np.abs(a - b)[inside].mean())
    assert np.mean(warped) < 0.75 * np.mean(plain)


def test_frame_step_keeps_every_kth_frame(tmp_path: Path) -> None:
    # 30 fps simulated, every 3rd frame kept: 10 fps, frames renumbered 1..6, and each kept
    # frame is exactly the simulated frame 1, 4, 7, ... of the full-rate rendering.
    args = "synth cotton --frames 6 --width 160 --height 96 --seed 2 --camera drone --frame-step 3"
    res = CliRunner().invoke(app, [*args.split(), "--out", str(tmp_path / "k3")])
    assert res.exit_code == 0, res.output
    seq = tmp_path / "k3" / "cotton-00"
    info = read_seqinfo(seq)
    assert (info.frame_rate, info.seq_length) == (10, 6)
    assert sorted(p.name for p in (seq / "img1").iterdir())[-1] == "000006.jpg"
    gt, det = read_gt(seq / "gt/gt.txt"), read_det(seq / "det/det.txt")
    assert set(gt[:, 0]) == set(range(1, 7)) and det[:, 0].max() <= 6
    seed = int(np.random.SeedSequence(2).generate_state(1)[0])  # what the split gives -00
    full = render_sequence(
        "cotton",
        tmp_path,
        name="k1",
        seed=seed,
        width=160,
        height=96,
        n_frames=16,
        camera="drone",
    )
    gt1 = read_gt(full / "gt/gt.txt")
    motion, motion1 = read_camera_motion(seq), read_camera_motion(full)
    for k in range(1, 7):
        f = 3 * (k - 1) + 1
        rows = gt[gt[:, 0] == k][:, 2:]
        rows1 = gt1[gt1[:, 0] == f][:, 2:]  # ids differ (numbered by first appearance)
        np.testing.assert_array_equal(
            rows[np.lexsort(rows.T[::-1])], rows1[np.lexsort(rows1.T[::-1])]
        )
        img = cv2.imread(str(seq / "img1" / f"{k:06d}.jpg"))
        np.testing.assert_array_equal(img, cv2.imread(str(full / "img1" / f"{f:06d}.jpg")))
        if k > 1:  # the kept frame's motion composes the three simulated steps
            composed = motion1[f] @ motion1[f - 1] @ motion1[f - 2]
            np.testing.assert_allclose(motion[k], composed / composed[2, 2], atol=1e-6)
    assert not np.allclose(motion[2], np.eye(3), atol=0.5)


def test_robot_and_drone_paths_are_field_like() -> None:
    # speeds in object box widths per frame at 30 fps (1 world unit = 1 px at the centre)
    box, n, fps = 37.0, 900, 30.0
    shot = Shot(width=960, height=540, n_frames=n, fps=fps, difficulty=0.5, ref=1.0)
    robot = robot_path(np.random.default_rng(0), shot, box=box)
    speed = np.abs(np.diff(robot.x)) / box
    assert speed[0] < 0.01  # starts from rest
    moving = speed > 0.05
    assert 0.15 <= np.median(speed[moving]) <= 0.4 and speed.max() <= 0.5
    start = np.flatnonzero(moving)[0]
    stop = start + np.flatnonzero(speed[start:] < 0.01)[0]
    assert (speed[stop : stop + 15] < 0.01).all()  # it stops for >= 0.5 s after driving...
    assert moving[stop + 15 :].any()  # ...and starts again
    shake = np.abs(np.diff(robot.y))
    assert 0 < np.median(shake) < 1.0  # small: under a pixel per frame
    drone = drone_path(np.random.default_rng(0), shot, box=box)
    step = np.hypot(np.diff(drone.x), np.diff(drone.y)) / box
    assert 0.15 <= np.median(step) <= 0.5 and np.ptp(drone.y) > 0.1 * 540  # both axes
    assert np.ptp(drone.dist) > 0.1 * drone.dist.mean()  # altitude change: zoom
    angle = np.degrees(drone.image_angles())
    assert np.ptp(angle) > 5  # heading turns
    jitter = np.abs(np.diff(angle, 2))
    assert np.median(jitter) > 0.02  # shake on top of the smooth turn


def test_camera_motion_file_round_trip(tmp_path: Path) -> None:
    h = np.array([[1.01, 0.002, -3.5], [-0.001, 0.99, 1.25], [1e-5, -2e-6, 1.0]])
    write_camera_motion(tmp_path / "camera.txt", np.stack([np.eye(3), h]))
    text = (tmp_path / "camera.txt").read_text()
    assert text.splitlines()[0] == "1,1,0,0,0,1,0,0,0,1"
    back = read_camera_motion(tmp_path)  # the sequence folder works too
    assert list(back) == [1, 2]
    np.testing.assert_allclose(back[2], h, rtol=1e-9)


@pytest.mark.parametrize(
    ("text", "line", "problem"),
    [
        (
            "1,1,0,0,0,1,0,0,0,1\n2,1,0,0,0,1,0,0,0\n",
            2,
            "expected 10 comma-separated values (frame, h11..h33), got 9",
        ),
        ("1,1,0,0,0,1,0,0,0,1\n\n3,1,0,x,0,1,0,0,0,1\n", 3, "column 4 ('x') is not a number"),
        ("1,1,0,0,0,1,0,0,0,nan\n", 1, "column 10 is nan (must be finite)"),
        ("1.5,1,0,0,0,1,0,0,0,1\n", 1, "frame 1.5 is not an integer >= 1"),
        ("0,1,0,0,0,1,0,0,0,1\n", 1, "frame 0 is not an integer >= 1"),
        (
            "1,1,0,0,0,1,0,0,0,1\n1,1,0,0,0,1,0,0,0,1\n",
            2,
            "frame 1 appears twice (first on line 1)",
        ),
        ("1,1,2,0,2,4,0,0,0,1\n", 1, "homography of frame 1 is singular"),
    ],
)
def test_camera_motion_reader_errors(tmp_path: Path, text: str, line: int, problem: str) -> None:
    path = tmp_path / "camera.txt"
    path.write_text(text)
    with pytest.raises(InputError) as err:
        read_camera_motion(path)
    assert str(err.value) == f"{path}:{line}: {problem}"


def test_camera_motion_reader_missing_or_empty(tmp_path: Path) -> None:
    with pytest.raises(InputError, match="camera motion file not found"):
        read_camera_motion(tmp_path / "camera.txt")
    (tmp_path / "camera.txt").write_text("\n\n")
    with pytest.raises(InputError, match="no camera motion lines"):
        read_camera_motion(tmp_path)
