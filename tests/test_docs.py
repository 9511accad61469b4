"""The README is a user's guide and every doc page is publishable: short, the own-video command
early, no lab-notebook references, no machine paths, no broken links."""

from __future__ import annotations

import re
from pathlib import Path

import pytest

from croptrack.experiments.report import portable_command

ROOT = Path(__file__).resolve().parents[1]
README = ROOT / "README.md"
PAGES = [README, *sorted((ROOT / "docs").glob("*.md"))]
MAX_README_LINES = 200
OWN_VIDEO_BY_LINE = 60
# A commit id: 7-40 hex digits with at least one digit and one letter (not a word, not a number).
COMMIT_ID = re.compile(r"\b(?=[0-9a-f]*[0-9])(?=[0-9a-f]*[a-f])[0-9a-f]{7,40}\b")
ISSUE = re.compile(r"\bissues?\s+#?\d+|(?<![\w&])#\d+\b", re.IGNORECASE)
MACHINE_PATH = re.compile(r"(?<![\w.~-])/(?:work|tmp|root|home)/")
LINK = re.compile(r"\]\(([^)\s]+)\)")


def test_readme_is_short_and_starts_with_the_own_video_command() -> None:
    lines = README.read_text().splitlines()
    assert len(lines) <= MAX_README_LINES
    first = next(
        i
        for i, line in enumerate(lines, 1)
        if re.search(r"croptrack track .*--detector onnx:", line)
    )
    assert first < OWN_VIDEO_BY_LINE


def test_readme_names_no_commit_or_issue() -> None:
    text = README.read_text()
    assert not COMMIT_ID.findall(text)
    assert not ISSUE.findall(text)


@pytest.mark.parametrize("page", PAGES, ids=lambda p: p.name)
def test_no_machine_paths(page: Path) -> None:
    found = [line for line in page.read_text().splitlines() if MACHINE_PATH.search(line)]
    assert not found, found


@pytest.mark.parametrize("page", PAGES, ids=lambda p: p.name)
def test_relative_links_resolve(page: Path) -> None:
    targets = [
        t for t in LINK.findall(page.read_text()) if "://" not in t and not t.startswith("#")
    ]
    missing = [t for t in targets if not (page.parent / t.split("#")[0]).exists()]
    assert targets or page != README, "the README's links were not found"
    assert not missing, missing


def test_the_patterns_catch_what_they_are_for() -> None:
    assert COMMIT_ID.findall("at commit 7c1141b, then 2ba32c1") == ["7c1141b", "2ba32c1"]
    assert not COMMIT_ID.findall("1280x720 reranking 20261217 deadbeef")
    assert ISSUE.findall("Issue 10 asked, see #12") == ["Issue 10", "#12"]
    assert MACHINE_PATH.search("-o /work/main/docs/results.md")
    assert not MACHINE_PATH.search("../shared/data and ~/.cache/croptrack")


def test_reports_print_no_absolute_paths(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.chdir(tmp_path)
    out = tmp_path / "docs" / "results.md"
    command = (
        f"croptrack experiment report {tmp_path}/runs/a+{tmp_path}/runs/b -o {out} "
        f"--images={tmp_path}/docs/images --title 'two words'"
    )
    assert portable_command(command) == (
        "croptrack experiment report runs/a+runs/b -o docs/results.md "
        "--images=docs/images --title 'two words'"
    )
    merged = portable_command(f"croptrack experiment compare {tmp_path}/d` and `croptrack x /y/z")
    assert merged.startswith("croptrack experiment compare d` and `croptrack x ")
    assert not merged.endswith(" /y/z")
