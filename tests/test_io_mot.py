"""MOTChallenge readers/writers: round trips, tolerated quirks, and every parser error."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from croptrack.errors import InputError
from croptrack.files import atomic_write_text
from croptrack.io import mot

SEQINFO = """[Sequence]
name=MOT17-02
imDir=img1
frameRate=30
seqLength=600
imWidth=1920
imHeight=1080
imExt=.jpg
"""


def _file(tmp_path: Path, text: str, name: str = "det.txt") -> Path:
    path = tmp_path / name
    path.write_text(text)
    return path


def _raises(path: Path, line: int | None, problem: str, call) -> None:
    """`call()` raises InputError whose message is `path:line: ...problem...`."""
    with pytest.raises(InputError) as info:
        call()
    message = str(info.value)
    where = f"{path}:{line}: " if line is not None else f"{path}: "
    assert message.startswith(where), message
    assert problem in message, message
    assert info.value.line == line


# --------------------------------------------------------------------------- reading


def test_read_det_keeps_file_order_pads_short_lines_and_tolerates_quirks(tmp_path: Path) -> None:
    text = (
        "2,-1,10,20,30,40,0.9,-1,-1,-1\n"
        "\n"
        "1,-1,-5,-6,7.5,8.25,0.5,\n"  # 7 columns + trailing comma; box partly outside image
        "  1,-1,100,200,10,20,0.75 , \r\n"  # surrounding whitespace, CRLF
        "3,-1,1,2,3,4,1,7,8\n"
    )
    det = mot.read_det(_file(tmp_path, text))
    expected = np.array(
        [
            [2, -1, 10, 20, 30, 40, 0.9, -1, -1, -1],
            [1, -1, -5, -6, 7.5, 8.25, 0.5, -1, -1, -1],
            [1, -1, 100, 200, 10, 20, 0.75, -1, -1, -1],
            [3, -1, 1, 2, 3, 4, 1, 7, 8, -1],
        ]
    )
    assert det.dtype == np.float64
    np.testing.assert_array_equal(det, expected)


def test_empty_files_have_zero_rows(tmp_path: Path) -> None:
    assert mot.read_det(_file(tmp_path, "")).shape == (0, 10)
    assert mot.read_gt(_file(tmp_path, "\n\n", "gt.txt")).shape == (0, 9)
    assert mot.read_results(_file(tmp_path, "", "r.txt")).shape == (0, 10)


def test_read_gt_defaults_for_short_lines(tmp_path: Path) -> None:
    gt = mot.read_gt(
        _file(tmp_path, "1,1,10,20,30,40\n1,2,5,5,5,5,0\n2,1,1,1,2,2,1,3,0.25\n", "gt.txt")
    )
    np.testing.assert_array_equal(
        gt,
        [
            [1, 1, 10, 20, 30, 40, 1, 1, 1],
            [1, 2, 5, 5, 5, 5, 0, 1, 1],
            [2, 1, 1, 1, 2, 2, 1, 3, 0.25],
        ],
    )


def test_read_100k_lines(tmp_path: Path) -> None:
    # The whole-text fast path (its speed is a benchmark matter, not asserted here).
    n = 100_000
    lines = [f"{i // 100 + 1},-1,{i * 0.5:.2f},{i % 700},50.5,60.25,0.9,-1,-1,-1" for i in range(n)]
    path = _file(tmp_path, "\n".join(lines) + "\n")
    det = mot.read_det(path)
    assert det.shape == (n, 10)
    assert det[-1, 0] == 1000 and det[-1, 2] == (n - 1) * 0.5 and det[-1, 3] == (n - 1) % 700


# --------------------------------------------------------------------------- parser errors


@pytest.mark.parametrize(
    ("bad_line", "problem"),
    [
        ("1,-1,10,20,30", "found 5 columns, expected 7 to 10"),
        ("1,-1,10,20,30,40,0.9,-1,-1,-1,5", "found 11 columns, expected 7 to 10"),
        ("1,-1,ten,20,30,40,0.9", "column 3 ('ten') is not a number"),
        ("1,-1,10,,30,40,0.9", "column 4 is empty"),
        ("1,-1,10,20,30,40,nan", "column 7 is nan (must be finite)"),
        ("1,-1,10,inf,30,40,0.9", "column 4 is inf (must be finite)"),
        ("1,-1,10,20,0,40,0.9", "width 0 is not positive"),
        ("1,-1,10,20,30,-4,0.9", "height -4 is not positive"),
        ("0,-1,10,20,30,40,0.9", "frame 0 is < 1"),
        ("1.5,-1,10,20,30,40,0.9", "frame 1.5 is not an integer"),
        ("1,2.5,10,20,30,40,0.9", "id 2.5 is not an integer"),
    ],
)
def test_det_errors_name_file_line_and_problem(tmp_path: Path, bad_line: str, problem: str) -> None:
    # the bad line is line 4: a good line, a blank line, another good line come first
    text = f"1,-1,1,2,3,4,0.5\n\n1,-1,1,2,3,4,0.5,-1,-1,-1\n{bad_line}\n2,-1,1,2,3,4,0.5\n"
    path = _file(tmp_path, text)
    _raises(path, 4, problem, lambda: mot.read_det(path))


@pytest.mark.parametrize(
    ("bad_line", "problem"),
    [
        ("2,1,10,20", "found 4 columns, expected 6 to 9"),
        ("2,1,10,20,30,40,1,1,1,1", "found 10 columns, expected 6 to 9"),
        ("2,x,10,20,30,40", "column 2 ('x') is not a number"),
        ("2,1,10,20,30,40,1,1,NaN", "column 9 is nan"),
        ("-3,1,10,20,30,40", "frame -3 is < 1"),
        ("2,1,10,20,-1,40", "width -1 is not positive"),
        ("1,7,10,20,30,40", "id 7 appears twice in frame 1 (first at line 1)"),
    ],
)
def test_gt_errors_name_file_line_and_problem(tmp_path: Path, bad_line: str, problem: str) -> None:
    path = _file(tmp_path, f"1,7,1,2,3,4\n2,7,1,2,3,4,1,1,1\n{bad_line}\n", "gt.txt")
    _raises(path, 3, problem, lambda: mot.read_gt(path))


def test_results_errors(tmp_path: Path) -> None:
    path = _file(tmp_path, "1,1,1,2,3,4,1\n1,2,1,2,3,4,1\n1,1,5,5,5,5,1\n", "seq.txt")
    _raises(
        path, 3, "id 1 appears twice in frame 1 (first at line 1)", lambda: mot.read_results(path)
    )
    path = _file(tmp_path, "1,1,1,2,3,4\n", "short.txt")
    _raises(path, 1, "found 6 columns, expected 7 to 10", lambda: mot.read_results(path))


def test_missing_and_binary_files(tmp_path: Path) -> None:
    missing = tmp_path / "nope.txt"
    _raises(missing, None, "file not found", lambda: mot.read_det(missing))
    binary = tmp_path / "bin.txt"
    binary.write_bytes(b"\xff\xfe\x00garbage")
    _raises(binary, None, "not UTF-8 text", lambda: mot.read_gt(binary))


# --------------------------------------------------------------------------- writing


def test_det_round_trip_and_atomic_write(tmp_path: Path) -> None:
    rows = np.array([[3, -1, 1.25, 2.5, 30.125, 40, 0.8765], [1, -1, 1e-3, 1234.5678, 5, 6, 1.0]])
    path = tmp_path / "seq" / "det" / "det.txt"  # parent folders are created
    mot.write_det(path, rows)
    assert path.read_text().splitlines()[0] == "3,-1,1.25,2.5,30.125,40,0.8765,-1,-1,-1"
    back = mot.read_det(path)
    np.testing.assert_array_equal(back[:, :7], rows)
    np.testing.assert_array_equal(back[:, 7:], -1)
    assert sorted(p.name for p in path.parent.iterdir()) == ["det.txt"]  # no temp file left
    with pytest.raises(ValueError, match="NaN or inf"):
        mot.write_det(path, np.array([[1, -1, np.nan, 2, 3, 4, 1]]))
    with pytest.raises(ValueError, match=r"\(N, 7..10\)"):
        mot.write_det(path, np.zeros((2, 5)))
    np.testing.assert_array_equal(mot.read_det(path)[:, :7], rows)  # failed writes left it intact


def test_gt_round_trip(tmp_path: Path) -> None:
    rows = np.array([[1, 4, 10.5, 20, 30, 40, 1, 2, 0.5], [2, 4, 11, 21, 30, 40, 0, 3, 1]])
    path = tmp_path / "gt.txt"
    mot.write_gt(path, rows)
    assert path.read_text() == "1,4,10.5,20,30,40,1,2,0.5\n2,4,11,21,30,40,0,3,1\n"
    np.testing.assert_array_equal(mot.read_gt(path), rows)
    mot.write_gt(path, np.empty((0, 9)))
    assert path.read_text() == "" and mot.read_gt(path).shape == (0, 9)


def test_results_are_sorted_by_frame_then_id(tmp_path: Path) -> None:
    rows = np.array(
        [
            [2, 5, 1, 1, 2, 2, 0.9, 99],  # extra columns are dropped
            [1, 9, 1, 1, 2, 2, 0.8, 99],
            [2, 1, 3, 3, 2, 2, 0.7, 99],
        ]
    )
    path = tmp_path / "res" / "seq.txt"
    mot.write_results(path, rows)
    assert path.read_text().splitlines() == [
        "1,9,1,1,2,2,0.8,-1,-1,-1",
        "2,1,3,3,2,2,0.7,-1,-1,-1",
        "2,5,1,1,2,2,0.9,-1,-1,-1",
    ]
    np.testing.assert_array_equal(mot.read_results(path)[:, 1], [9, 1, 5])


def test_atomic_write_text_replaces_existing_file(tmp_path: Path) -> None:
    path = tmp_path / "a.txt"
    path.write_text("old")
    atomic_write_text(path, "new")
    assert path.read_text() == "new"
    assert [p.name for p in tmp_path.iterdir()] == ["a.txt"]


# --------------------------------------------------------------------------- seqinfo


def test_seqinfo_round_trip_file_or_folder(tmp_path: Path) -> None:
    (tmp_path / "seqinfo.ini").write_text(SEQINFO)
    info = mot.read_seqinfo(tmp_path)
    assert info == mot.SeqInfo("MOT17-02", 30.0, 600, 1920, 1080, "img1", ".jpg")
    assert mot.read_seqinfo(tmp_path / "seqinfo.ini") == info
    out = tmp_path / "copy"
    mot.write_seqinfo(out, mot.SeqInfo("x", 29.97, 10, 64, 48))
    assert (out / "seqinfo.ini").read_text() == (
        "[Sequence]\nname=x\nimDir=img1\nframeRate=29.97\nseqLength=10\n"
        "imWidth=64\nimHeight=48\nimExt=.jpg\n"
    )
    assert mot.read_seqinfo(out) == mot.SeqInfo("x", 29.97, 10, 64, 48)
    with pytest.raises(ValueError, match="frameRate must be > 0"):
        mot.write_seqinfo(out, mot.SeqInfo("x", 0.0, 10, 64, 48))


@pytest.mark.parametrize(
    ("text", "line", "problem"),
    [
        ("name=a\nframeRate=30\n", 1, "no [Sequence] section header"),
        ("[Other]\nname=a\n", None, "missing [Sequence] section"),
        (SEQINFO.replace("seqLength=600\n", ""), None, "missing key 'seqLength'"),
        (SEQINFO.replace("frameRate=30", "frameRate=fast"), 4, "frameRate='fast' is not a number"),
        (SEQINFO.replace("seqLength=600", "seqLength=6.5"), 5, "seqLength='6.5' is not an integer"),
        (SEQINFO.replace("frameRate=30", "frameRate=0"), 4, "frameRate must be > 0, got 0"),
        (SEQINFO.replace("imWidth=1920", "imWidth=-5"), 6, "imWidth must be > 0, got -5"),
        (SEQINFO.replace("imHeight=1080", "imHeight=0"), 7, "imHeight must be > 0, got 0"),
        (SEQINFO.replace("seqLength=600", "seqLength=0"), 5, "seqLength must be >= 1, got 0"),
        (SEQINFO + "imWidth=3\n", 9, "key 'imwidth' appears twice"),
    ],
)
def test_seqinfo_errors(tmp_path: Path, text: str, line: int | None, problem: str) -> None:
    path = _file(tmp_path, text, "seqinfo.ini")
    _raises(path, line, problem, lambda: mot.read_seqinfo(tmp_path))


def test_missing_seqinfo(tmp_path: Path) -> None:
    _raises(
        tmp_path / "seqinfo.ini",
        None,
        "seqinfo.ini file not found",
        lambda: mot.read_seqinfo(tmp_path),
    )


# --------------------------------------------------------------------------- sequences


def test_load_sequence_reads_what_is_present(tmp_path: Path) -> None:
    (tmp_path / "seqinfo.ini").write_text(SEQINFO.replace("seqLength=600", "seqLength=3"))
    mot.write_gt(tmp_path / "gt" / "gt.txt", np.array([[3, 1, 1, 1, 2, 2, 1, 1, 1]]))
    seq = mot.load_sequence(tmp_path)
    assert seq.info is not None and seq.info.seq_length == 3
    assert seq.det is None
    assert seq.gt is not None and seq.gt.shape == (1, 9)
    assert seq.path == tmp_path
    bare = tmp_path / "bare"
    bare.mkdir()
    assert mot.load_sequence(bare).info is None


def test_load_sequence_rejects_frames_beyond_seq_length(tmp_path: Path) -> None:
    (tmp_path / "seqinfo.ini").write_text(SEQINFO.replace("seqLength=600", "seqLength=2"))
    det = tmp_path / "det" / "det.txt"
    det.parent.mkdir()
    det.write_text("1,-1,1,2,3,4,1\n\n2,-1,1,2,3,4,1\n3,-1,1,2,3,4,1\n")
    _raises(
        det,
        4,
        f"frame 3 is beyond seqLength=2 of {tmp_path / 'seqinfo.ini'}",
        lambda: mot.load_sequence(tmp_path),
    )


# --------------------------------------------------------------------------- features


def test_read_features(tmp_path: Path) -> None:
    feats = np.arange(12, dtype=np.float64).reshape(3, 4)
    path = tmp_path / "det.npy"
    np.save(path, feats)
    out = mot.read_features(path, 3)
    assert out.dtype == np.float32 and out.shape == (3, 4)
    np.testing.assert_array_equal(out, feats)
    det = tmp_path / "det.txt"
    _raises(
        path,
        None,
        f"3 feature rows but {det} has 5 detection rows",
        lambda: mot.read_features(path, 5, det),
    )
    np.save(path, np.zeros(3))
    _raises(
        path,
        None,
        "must be a 2-D array (rows, dims), got shape (3,)",
        lambda: mot.read_features(path, 3),
    )
    feats[1, 2] = np.inf
    np.save(path, feats)
    _raises(
        path, None, "feature row 1 (0-based) has NaN or inf", lambda: mot.read_features(path, 3)
    )
    path.write_text("not numpy")
    _raises(path, None, "not a readable .npy array", lambda: mot.read_features(path, 3))


# --------------------------------------------------------------------------- boxes and frames


def test_box_conversions_and_clipping() -> None:
    tlwh = np.array([[10.0, 20.0, 30.0, 40.0], [-5.0, 700.0, 20.0, 50.0]])
    xyxy = mot.tlwh_to_xyxy(tlwh)
    np.testing.assert_array_equal(xyxy, [[10, 20, 40, 60], [-5, 700, 15, 750]])
    np.testing.assert_array_equal(mot.xyxy_to_tlwh(xyxy), tlwh)
    np.testing.assert_array_equal(
        mot.clip_boxes(xyxy, 1280, 720), [[10, 20, 40, 60], [0, 700, 15, 720]]
    )
    assert tlwh[1, 0] == -5.0  # inputs are not modified


def test_frame_index_keeps_file_order() -> None:
    index = mot.frame_index(np.array([3.0, 1.0, 3.0, 2.0, 1.0]))
    assert sorted(index) == [1, 2, 3]
    np.testing.assert_array_equal(index[1], [1, 4])
    np.testing.assert_array_equal(index[2], [3])
    np.testing.assert_array_equal(index[3], [0, 2])
    assert mot.frame_index(np.empty(0)) == {}
