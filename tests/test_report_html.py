"""report.html of a run, a batch and the demo: what the page says, that its links resolve and
that it reaches nothing outside its folder, and what headless Chromium draws of it."""

from __future__ import annotations

import csv
import json
import re
import shutil
import subprocess
from html.parser import HTMLParser
from pathlib import Path

import cv2
import numpy as np
import pytest
from typer.testing import CliRunner

from croptrack.cli import app
from croptrack.data.synth import render_sequence
from croptrack.io import read_results
from croptrack.io.mot import write_results
from croptrack.report import REPORT, write_report
from croptrack.report.data import TrackTable
from croptrack.report.frames import key_frames

FAST = ["--embedder", "hsv", "--no-progress"]
CHROMIUM = next(
    (p for p in map(shutil.which, ("chromium", "chromium-browser", "google-chrome")) if p), None
)
NO_CHROMIUM = (
    "headless Chromium not found: install it to render the report (Debian/Ubuntu: "
    "apt-get install -y chromium; .ci/run does)"
)


class Page(HTMLParser):
    """The parts of a page the tests read: every href/src, and each table's cell texts."""

    def __init__(self, text: str) -> None:
        super().__init__()
        self.refs: list[str] = []
        self.tables: dict[str, list[list[str]]] = {}
        self._table: list[list[str]] | None = None
        self._cell: list[str] | None = None
        self.feed(text)

    def handle_starttag(self, tag: str, attrs: list[tuple[str, str | None]]) -> None:
        a = dict(attrs)
        self.refs += [v for k, v in attrs if k in ("href", "src") and v is not None]
        if tag == "table":
            self._table = self.tables.setdefault(a.get("id") or f"t{len(self.tables)}", [])
        elif tag == "tr" and self._table is not None:
            self._table.append([])
        elif tag in ("td", "th"):
            self._cell = []

    def handle_endtag(self, tag: str) -> None:
        if tag in ("td", "th") and self._cell is not None and self._table is not None:
            self._table[-1].append("".join(self._cell).strip())
            self._cell = None
        elif tag == "table":
            self._table = None

    def handle_data(self, data: str) -> None:
        if self._cell is not None:
            self._cell.append(data)


def _read(path: Path) -> tuple[str, Page]:
    text = path.read_text(encoding="utf-8")
    return text, Page(text)


def _check_offline(page_path: Path) -> Page:
    """No external URL anywhere, and every link or source is a data URI or a file beside it."""
    text, page = _read(page_path)
    assert "http://" not in text and "https://" not in text
    for ref in page.refs:
        assert not ref.startswith("//"), ref
        if not ref.startswith("data:"):
            assert (page_path.parent / ref).is_file(), ref
    return page


def _counts(path: Path) -> dict[str, int]:
    return {r["class"]: int(r["objects"]) for r in csv.DictReader(path.open())}


@pytest.fixture(scope="module")
def run(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A real `croptrack track` run of a 30-frame rendered cotton sequence."""
    root = tmp_path_factory.mktemp("report")
    seq = render_sequence("cotton", root / "data", n_frames=30, width=320, height=192, seed=1)
    out = root / "run"
    result = CliRunner().invoke(app, ["track", str(seq), "--out", str(out), *FAST])
    assert result.exit_code == 0, result.output
    return out


def test_track_writes_a_report_with_its_counts_and_video(run: Path) -> None:
    summary = json.loads((run / "summary.json").read_text())
    assert summary["outputs"][-1] == REPORT and (run / REPORT).is_file()
    page = _check_offline(run / REPORT)
    text = (run / REPORT).read_text()
    counts = _counts(run / "counts.csv")
    table = page.tables["counts"]
    assert table[0] == ["class", "objects"]
    assert table[-1] == ["all", str(counts["all"])]  # 21 objects, as counts.csv says
    assert [r[1] for r in table[1:-1]] == [str(n) for c, n in counts.items() if c != "all"]
    facts = dict(page.tables["summary"][1:])
    assert facts["frames"] == "30" and facts["config"] == "default"
    assert facts["tracks (ids)"] == str(summary["tracks"])
    assert 'src="cotton-1.mp4"' in text  # the video by a relative link, not copied
    thumbs = [r for r in page.refs if r.startswith("data:image/jpeg")]
    assert 2 <= len(thumbs) <= 6  # the first and last frames at least
    assert {r for r in page.refs if not r.startswith("data:")} >= {
        "cotton-1.txt",
        "cotton-1.mp4",
        "counts.csv",
        "summary.json",
    }
    size = (run / REPORT).stat().st_size
    stated = re.search(r"this page is (\d+) KB", text)
    assert stated is not None and abs(int(stated.group(1)) - size / 1024) < 1
    assert size < 600_000


def test_rebuild_overwrite_and_a_users_page(run: Path, tmp_path: Path) -> None:
    folder = tmp_path / "run"
    shutil.copytree(run, folder)
    (folder / REPORT).unlink()
    result = CliRunner().invoke(app, ["report", str(folder)])
    assert result.exit_code == 0, result.output
    assert (folder / REPORT).read_bytes()[:15] == b"<!DOCTYPE html>"
    again = CliRunner().invoke(app, ["report", str(folder)])  # our own page: replaced
    assert again.exit_code == 0, again.output
    outputs = json.loads((folder / "summary.json").read_text())["outputs"]
    assert outputs.count(REPORT) == 1
    (folder / REPORT).write_text("my notes\n")  # a user's page: never replaced
    refused = CliRunner().invoke(app, ["report", str(folder)])
    assert refused.exit_code == 2 and "is not a croptrack report" in refused.output
    assert (folder / REPORT).read_text() == "my notes\n"
    nothing = CliRunner().invoke(app, ["report", str(tmp_path)])
    assert nothing.exit_code == 2 and "not a croptrack run or batch folder" in nothing.output


def test_eval_metrics_in_the_run_folder_are_shown(run: Path, tmp_path: Path) -> None:
    folder = tmp_path / "run"
    shutil.copytree(run, folder)
    data = run.parent / "data"
    scores = ["eval", "--gt", str(data), "--results", str(folder), "--json"]
    assert CliRunner().invoke(app, [*scores, str(folder / "metrics.json")]).exit_code == 0
    assert CliRunner().invoke(app, ["report", str(folder)]).exit_code == 0
    metrics = json.loads((folder / "metrics.json").read_text())
    table = _check_offline(folder / REPORT).tables["metrics"]
    assert [r[0] for r in table[1:]] == list(metrics)  # cotton-1, COMBINED
    assert table[0][1:10] == ["HOTA", "DetA", "AssA", "MOTA", "IDF1", "IDP", "IDR", "IDsw", "Frag"]
    assert table[1][1] == f"{metrics['cotton-1']['HOTA']:.2f}"
    assert table[1][8] == str(metrics["cotton-1"]["IDsw"])


def test_a_failing_report_keeps_the_results(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, caplog: pytest.LogCaptureFixture
) -> None:
    import croptrack.report.run as report_run

    def broken(files: object) -> str:
        raise RuntimeError("no plot today")

    monkeypatch.setattr(report_run, "run_page", broken)
    seq = tmp_path / "seq"
    render_sequence("cotton", tmp_path, name="seq", n_frames=8, width=160, height=96, seed=2)
    out = tmp_path / "out"
    result = CliRunner().invoke(app, ["track", str(seq), "--out", str(out), *FAST, "--no-video"])
    assert result.exit_code == 0, result.output
    assert "no report.html written (no plot today); the results are kept" in caplog.text
    assert len(read_results(out / "seq.txt")) and not (out / REPORT).exists()
    summary = json.loads((out / "summary.json").read_text())
    assert REPORT not in summary["outputs"] and summary["status"] == "done"
    rerun = CliRunner().invoke(app, ["track", str(seq), "--out", str(out), *FAST, "--overwrite"])
    assert rerun.exit_code == 0, rerun.output  # still a run folder croptrack may replace


def _hand_run(folder: Path) -> None:
    """A run folder written by hand: tracks 1 (frames 1-10), 2 (1-3: short), 3 (13-20), 4
    (5-20); the counting stage merged 1 and 3 into object 1 and kept 4 as object 2."""
    rows = []
    for tid, first, last in ((1, 1, 10), (2, 1, 3), (3, 13, 20), (4, 5, 20)):
        for f in range(first, last + 1):
            x = 10 * tid + 3 * f  # every box moves 3 px right and 4 px down a frame
            rows.append([f, tid, x, 4 * f, 10, 12, 0.9])
    rows = np.array(rows, dtype=float)
    folder.mkdir()
    write_results(folder / "hand.txt", rows)
    counted = rows[rows[:, 1] != 2].copy()
    counted[:, 1] = np.where(counted[:, 1] == 4, 2, 1)
    write_results(folder / "hand.counted.txt", counted)
    (folder / "counts.csv").write_text("class,objects,min_track_length\n0,3,5\nall,3,5\n")
    outputs = ["hand.txt", "hand.counted.txt", "counts.csv", "summary.json"]
    summary = {"source": "by hand", "frames": 20, "min_track_length": 5, "status": "done"}
    (folder / "summary.json").write_text(json.dumps({**summary, "outputs": outputs}))


def test_track_table_figures_checked_by_hand(tmp_path: Path) -> None:
    _hand_run(tmp_path / "hand")
    tracks = TrackTable.read(tmp_path / "hand" / "hand.txt", "0")
    assert tracks.ids.tolist() == [1, 2, 4, 3]  # by first frame
    assert tracks.length.tolist() == [10, 3, 16, 8]
    per_frame, new = tracks.per_frame(20)
    assert per_frame[:5].tolist() == [2, 2, 2, 1, 2] and per_frame[10:13].tolist() == [1, 1, 2]
    assert np.flatnonzero(new).tolist() == [0, 4, 12] and new[0] == 2
    motion = tracks.apparent_motion(20)
    assert np.isnan(motion[0]) and np.allclose(motion[1:], 5.0)  # hypot(3, 4)
    # counted at the 5th frame: track 1 at frame 5, track 4 at frame 9, track 3 at frame 17
    curve = tracks.counted_by_frame(5, 20)
    assert curve[[3, 4, 7, 8, 15, 16, 19]].tolist() == [0, 1, 1, 2, 2, 3, 3]
    counted = TrackTable.read(tmp_path / "hand" / "hand.counted.txt")
    assert tracks.merged_groups(counted) == {1: 1, 3: 1}
    assert key_frames(new) == [1, 5, 13, 20]


def test_hand_written_run_page(tmp_path: Path) -> None:
    _hand_run(tmp_path / "hand")
    page = _check_offline(write_report(tmp_path / "hand"))
    text = (tmp_path / "hand" / REPORT).read_text()
    assert "4 tracks; 1 shorter than 5 frames" in text
    assert "2 merged into 1 objects by the counting stage" in text
    assert "Counting stage (2 objects" in text
    assert page.tables["counts"][-1] == ["all", "3"]
    assert "<video" not in text  # no video: no player, no thumbnails


@pytest.fixture(scope="module")
def batch(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A batch of two rendered sequences and one with a corrupt det.txt."""
    root = tmp_path_factory.mktemp("batch")
    for i in range(2):
        render_sequence("cotton", root / "in", n_frames=12, width=160, height=96, seed=i)
    shutil.copytree(root / "in" / "cotton-1", root / "in" / "broken")
    with open(root / "in" / "broken" / "det" / "det.txt", "a") as fh:
        fh.write("1,-1,not,a,number\n")
    out = root / "out"
    args = ["batch", str(root / "in"), "--out", str(out), *FAST, "--no-processes", "--workers", "1"]
    result = CliRunner().invoke(app, args)
    assert result.exit_code == 1, result.output  # one source failed
    return out


def test_batch_report_rows_totals_failures(batch: Path) -> None:
    page = _check_offline(batch / REPORT)
    table = page.tables["videos"]
    header, rows, total = table[0], table[1:-1], table[-1]
    assert [r[0] for r in rows] == ["broken", "cotton-0", "cotton-1"]
    assert [r[1] for r in rows] == ["failed", "done", "done"]
    column = header.index("all")
    alls = [_counts(batch / n / "counts.csv")["all"] for n in ("cotton-0", "cotton-1")]
    assert [r[column] for r in rows[1:]] == [str(n) for n in alls]
    assert total[0] == "season total" and total[column] == str(sum(alls))
    assert total[header.index("frames")] == "24"
    links = [r for r in page.refs if r.endswith(REPORT)]
    assert links == ["cotton-0/report.html", "cotton-1/report.html"]
    for name in ("cotton-0", "cotton-1"):
        _check_offline(batch / name / REPORT)
    text = (batch / REPORT).read_text()
    error = json.loads((batch / "manifest.json").read_text())["sources"]["broken"]["error"]
    assert "det.txt" in error and f"broken: {error}" in text.replace("&#x27;", "'")
    assert "data:image/png;base64," in text  # the bar chart
    rebuilt = CliRunner().invoke(app, ["report", str(batch), "--runs"])
    assert rebuilt.exit_code == 0 and rebuilt.output.count("wrote") == 3, rebuilt.output


def test_demo_report(tmp_path: Path) -> None:
    out = tmp_path / "demo"
    args = ["demo", "--out", str(out), "--frames", "12", "--embedder", "hsv"]
    result = CliRunner().invoke(app, args)
    assert result.exit_code == 0, result.output
    page = _check_offline(out / REPORT)
    assert REPORT in json.loads((out / "croptrack.json").read_text())["outputs"]
    metrics = json.loads((out / "metrics.json").read_text())
    table = page.tables["metrics"]
    assert [r[0] for r in table[1:]] == list(metrics)
    hota = table[0].index("HOTA")
    default = next(r for r in table[1:] if r[0] == "default")
    assert default[hota] == f"{metrics['default']['HOTA']:.2f}"
    assert "cotton-demo-default.mp4" in page.refs
    text = (out / REPORT).read_text()
    assert 'id="count"' in text and 'alt="metrics.png"' in text  # our count plot, the demo's


def _screenshot(page: Path, png: Path, width: int, height: int) -> np.ndarray:
    """Headless Chromium's picture of `page` (a file opened from disk, as a user would)."""
    assert CHROMIUM is not None
    args = [
        CHROMIUM,
        "--headless",
        "--no-sandbox",
        "--disable-gpu",
        "--hide-scrollbars",
        f"--user-data-dir={png.parent / 'profile'}",
        f"--window-size={width},{height}",
        f"--screenshot={png}",
        page.resolve().as_uri(),
    ]
    subprocess.run(args, capture_output=True, timeout=120, check=True)
    image = cv2.imread(str(png))
    assert image is not None and image.shape[:2] == (height, width)
    return image


@pytest.mark.skipif(CHROMIUM is None, reason=NO_CHROMIUM)
def test_chromium_draws_the_report_and_its_counts_table(run: Path, tmp_path: Path) -> None:
    whole = _screenshot(run / REPORT, tmp_path / "whole.png", 1000, 1600)
    ink = (whole < 200).any(axis=2)
    assert whole.std() > 20 and ink.mean() > 0.05  # text, thumbnails and plots, not blank
    # the counts table alone: everything else hidden, the same page otherwise
    text = (run / REPORT).read_text()
    only = tmp_path / "only-counts.html"
    hide = "<style>section:not(#run-counts),h1,p.sub,footer{display:none}</style></head>"
    only.write_text(text.replace("</head>", hide, 1))
    image = _screenshot(only, tmp_path / "counts.png", 600, 400)
    header = np.all(np.abs(image.astype(int) - (0xF6, 0xF3, 0xEE)) <= 2, axis=2)  # th #eef3f6
    rows, cols = np.nonzero(header)
    assert header.sum() > 500, "the table's header cells are not drawn"
    box = (image[rows.min() : rows.max() + 60, cols.min() : cols.max() + 1] < 120).all(axis=2)
    assert box.sum() > 50  # dark text: "class", "objects" and the counts
    assert not (image[300:, :] < 120).all(axis=2).any()  # nothing but the short table
