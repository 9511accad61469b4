"""The README's commands as a newcomer runs them from a fresh clone.

Every command of the README block marked for this test runs, in order, in an empty folder, with
the plug-in detector docs/detectors.md shows written to `mydet.py` there; a path into
`../shared` (the project's data folder, not part of a clone) is replaced by a small stand-in
file. The command synopses of the README and docs/ name only options the commands have.
Commands left out of the block, and why:

- `croptrack demo` (about 50 s; tests/test_cli_demo.py runs it on 20 frames) and the set-up
  lines (`pip install`, the test suite itself: CI runs them from `.ci/run`);
- `croptrack experiment ...` (minutes, on the datasets of `../shared`);
- `croptrack batch ... --scheduler tcp://SCHED:8786` and the `dask` lines (a cluster on other
  machines; tests/test_batch.py starts one on 127.0.0.1);
- the README's own-video examples (`field.mp4`, `det.txt`, `SEQ`, `--detector onnx:best.onnx`,
  the webcam: a user's files, model and camera; tests/test_onnx_detector.py builds a model and
  tracks a video made in the test).
"""

from __future__ import annotations

import json
import shlex
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
README = ROOT / "README.md"
DOCS = sorted((ROOT / "docs").glob("*.md"))
PLUGIN_DOC = ROOT / "docs" / "detectors.md"
MARKER = "<!-- tests/test_readme_commands.py runs every command of the next block -->"
PLUGIN_FIRST_LINE = "# mydet.py"
STRAWBERRY_GT = "../shared/data/strawberry-gt/aiwei_1/gt/gt.txt"
# strawberry ground truth: frame, class name, id, x, y, w, h, -1, -1, -1, 0
STRAWBERRY_ROWS = "1,Ripe,1,10,20,30,40,-1,-1,-1,0\n2,Ripe,1,12,20,30,40,-1,-1,-1,0\n"
TIMEOUT_S = 120
GROUPS = ("convert", "experiment")  # commands whose next word is a subcommand
EXPERIMENTS = ("compare", "ablation", "association", "noise", "report")


def _fenced_block(text: str, start: int, lang: str) -> str:
    """The body of the first ```lang fenced block at or after `start`."""
    opening = f"```{lang}\n"
    begin = text.index(opening, start) + len(opening)
    return text[begin : text.index("\n```", begin)]


def readme_commands() -> list[list[str]]:
    """The marked block's commands as argument lists (comments and blank lines dropped)."""
    text = README.read_text()
    assert text.count(MARKER) == 1, "the README lost its marked command block"
    lines = _fenced_block(text, text.index(MARKER), "bash").splitlines()
    return [args for line in lines if (args := shlex.split(line, comments=True))]


def readme_plugin() -> str:
    """The example plug-in detector, `mydet.py`, that the README points to."""
    text = PLUGIN_DOC.read_text()
    return _fenced_block(text, text.index(f"```python\n{PLUGIN_FIRST_LINE}\n"), "python")


def _croptrack() -> str:
    """The `croptrack` script of the environment running the tests."""
    script = Path(sys.executable).with_name("croptrack")
    found = str(script) if script.is_file() else shutil.which("croptrack")
    if found is None:
        pytest.skip("no croptrack script installed")
    return found


def test_the_block_covers_each_kind_of_command() -> None:
    commands = readme_commands()
    assert all(args[0] == "croptrack" for args in commands)
    kinds = {args[1] for args in commands}
    assert kinds >= {"--help", "synth", "perturb", "track", "eval", "convert"}
    assert any("mydet:detect" in args for args in commands)


def test_readme_commands_run_from_an_empty_folder(tmp_path: Path) -> None:
    (tmp_path / "mydet.py").write_text(readme_plugin())
    standin = tmp_path / "strawberry-gt.txt"
    standin.write_text(STRAWBERRY_ROWS)
    exe = _croptrack()
    outputs: dict[str, str] = {}
    for args in readme_commands():
        args = [standin.as_posix() if a == STRAWBERRY_GT else a for a in args]
        assert not any("../shared" in a for a in args), f"no stand-in for {args}"
        done = subprocess.run(
            [exe, *args[1:]],
            cwd=tmp_path,
            capture_output=True,
            text=True,
            timeout=TIMEOUT_S,
        )
        command = shlex.join(args)
        assert done.returncode == 0, f"{command}\n{done.stdout}\n{done.stderr}"
        outputs[command] = done.stdout
    assert "synth" in outputs["croptrack --help"] and "track" in outputs["croptrack --help"]

    runs = tmp_path / "runs"
    for run in ("cotton", "cotton-A", "mydet"):
        summary = json.loads((runs / run / "summary.json").read_text())
        assert summary["status"] == "done" and summary["frames"] == 30, run
        assert summary["counted"] > 0, run
    assert (runs / "cotton" / "cotton-00.mp4").stat().st_size > 0
    scores = json.loads((runs / "cotton" / "scores.json").read_text())
    assert scores["cotton-00"]["HOTA"] > 50  # the default tracker on level-B boxes
    assert (tmp_path / "data-A" / "cotton-00" / "det" / "det.txt").stat().st_size > 0
    gt = (tmp_path / "aiwei_1" / "gt" / "gt.txt").read_text().splitlines()
    assert len(gt) == 2 and gt[0].split(",")[:2] == ["1", "1"]


def _synopsis_options() -> list[tuple[tuple[str, ...], str]]:
    """(command, option) for every `--option` in the ```text synopses of the README and docs/:
    an option belongs to the `croptrack ...` command before it on its line, or on the lines
    above when the line continues one; `a|b` names either command, `all but report:` the
    experiments."""
    text = "\n".join(page.read_text() for page in [README, *DOCS])
    found, start = [], 0
    experiments = tuple(("experiment", name) for name in EXPERIMENTS if name != "report")
    while (at := text.find("```text\n", start)) != -1:
        block = _fenced_block(text, at, "text")
        start = at + len(block)
        current: tuple[tuple[str, ...], ...] = ()
        for line in block.splitlines():
            if line.strip().startswith("all but report:"):
                current = experiments
            words = line.split()
            for i, word in enumerate(words):
                token = word.strip("[]()").split("=")[0]
                if word == "croptrack" and i + 1 < len(words):
                    current = ((words[i + 1],),)
                    if words[i + 1] in GROUPS and i + 2 < len(words):
                        current = tuple((words[i + 1], n) for n in words[i + 2].split("|"))
                elif token.startswith("--"):
                    found += [(command, token) for command in current]
    return found


def test_synopsis_options_exist() -> None:
    """Every option the command synopses show (README, docs/) is one the command has."""
    from typer.testing import CliRunner

    from croptrack.cli import app

    options = _synopsis_options()
    assert len(options) > 40, "the synopses were not found"
    helps: dict[tuple[str, ...], str] = {}
    missing = []
    for command, option in options:
        if command not in helps:
            result = CliRunner().invoke(app, [*command, "--help"], env={"COLUMNS": "200"})
            assert result.exit_code == 0, (command, result.output)
            helps[command] = result.output
        if f"{option} " not in helps[command] and f"{option}\n" not in helps[command]:
            missing.append(f"croptrack {' '.join(command)} {option}")
    assert not missing, missing


def test_streaming_example_runs_on_a_video(tmp_path: Path) -> None:
    """The README's streaming example, on a `field.mp4` made here (its detector is a stub
    returning one box per frame, so each frame prints that box's track: id 1, class 0)."""
    import cv2
    import numpy as np

    text = README.read_text()
    example = _fenced_block(text, text.index("Streaming inside a robot's loop"), "python")
    assert 'open_frames("field.mp4")' in example
    frames = 8
    writer = cv2.VideoWriter(
        str(tmp_path / "field.mp4"), cv2.VideoWriter_fourcc(*"mp4v"), 10.0, (160, 120)
    )
    rng = np.random.default_rng(0)
    for _ in range(frames):
        writer.write(rng.integers(0, 255, (120, 160, 3), dtype=np.uint8))
    writer.release()
    done = subprocess.run(
        [sys.executable, "-c", example],
        cwd=tmp_path,
        capture_output=True,
        text=True,
        timeout=TIMEOUT_S,
    )
    assert done.returncode == 0, done.stderr
    printed = [line.split() for line in done.stdout.splitlines()]
    assert printed == [[str(frame), "1", "0"] for frame in range(1, frames + 1)]
