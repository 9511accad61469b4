"""`croptrack eval`: score MOTChallenge result files against ground truth with TrackEval."""

from __future__ import annotations

import csv
import io
import json
from pathlib import Path
from typing import TYPE_CHECKING, Annotated

import typer

from croptrack.cli._common import user_errors
from croptrack.errors import ConfigError
from croptrack.names import DEFAULT_MIN_TRACK_LENGTH, METRIC_KEYS

if TYPE_CHECKING:
    from rich.table import Table


def _table(scores: dict[str, dict[str, float | int]], keys: tuple[str, ...] = METRIC_KEYS) -> Table:
    from rich import box
    from rich.table import Table

    from croptrack.eval.keys import COMBINED

    table = Table(box=box.SIMPLE_HEAD, pad_edge=False)
    table.add_column("seq", no_wrap=True)
    for key in keys:
        table.add_column(key, justify="right", no_wrap=True)
    for seq, row in scores.items():
        cells = [str(v) if isinstance(v, int) else f"{v:.2f}" for v in row.values()]
        table.add_row(seq, *cells, style="bold" if seq == COMBINED else None)
    return table


def _csv_text(
    scores: dict[str, dict[str, float | int]], keys: tuple[str, ...] = METRIC_KEYS
) -> str:
    buf = io.StringIO()
    writer = csv.writer(buf, lineterminator="\n")
    writer.writerow(["seq", *keys])
    for seq, row in scores.items():
        writer.writerow([seq, *(row[k] for k in keys)])
    return buf.getvalue()


_COUNTED_ROW = ".counted"  # the row of a sequence's counted file: <seq>.counted


def _with_counted(
    tracks: dict[str, dict[str, float | int]], counted: dict[str, dict[str, float | int]]
) -> dict[str, dict[str, float | int]]:
    """The rows of the track files, each followed by its counted file's row (`<seq>.counted`),
    COMBINED by the counted files' COMBINED."""
    out = {}
    for seq, row in tracks.items():
        out[seq] = row
        if seq in counted:
            out[f"{seq}{_COUNTED_ROW}"] = counted[seq]
    return out


def check_outputs(outputs: dict[str, Path | None], gt: Path, results: Path) -> None:
    """ConfigError (one line, before scoring) for an output file that is an input of eval (a
    file inside the ground-truth folder, a result file or the summary.json beside them), a
    folder, below a file, or given twice: each is replaced whole when written."""
    read = {p.resolve() for p in (*results.glob("*.txt"), results / "summary.json")}
    seen: dict[Path, str] = {}
    for option, path in outputs.items():
        if path is None:
            continue
        target = path.resolve()
        problem = _output_problem(target, gt, results, read)
        if problem is None and target in seen:
            problem = f"is also the {seen[target]} file"
        if problem is not None:
            raise ConfigError(f"{option} {path}: {problem}; choose another file")
        seen[target] = option


def _output_problem(target: Path, gt: Path, results: Path, read: set[Path]) -> str | None:
    if target.is_relative_to(gt.resolve()):
        return f"is an input of eval (inside {gt})"
    if target in read:
        return f"is an input of eval (a file of {results})"
    if target.is_dir():
        return "is a folder, not a file"
    above = next(p for p in target.parents if p.exists())
    return None if above.is_dir() else f"lies below {above}, which is a file"


@user_errors
def eval_command(
    gt: Annotated[Path, typer.Option("--gt", help="Folder of <seq>/gt/gt.txt (+ seqinfo.ini).")],
    results: Annotated[Path, typer.Option("--results", help="Folder of <seq>.txt result files.")],
    json_out: Annotated[
        Path | None, typer.Option("--json", help="Write the scores as JSON here.")
    ] = None,
    csv_out: Annotated[
        Path | None, typer.Option("--csv", help="Write one row per sequence (and COMBINED).")
    ] = None,
    seqs: Annotated[
        str | None, typer.Option("--seqs", help="Comma-separated sequences (default: all).")
    ] = None,
    min_track_length: Annotated[
        int, typer.Option(min=1, help="Frames a result id needs to be counted as an object.")
    ] = DEFAULT_MIN_TRACK_LENGTH,
    counts_out: Annotated[
        Path | None,
        typer.Option("--counts", help="Write the counting table (CountErr, double, missed)."),
    ] = None,
) -> None:
    """Score tracker output with TrackEval: HOTA, DetA, AssA, MOTA, IDF1, IDP, IDR, IDsw, Frag.

    A second table gives the counting error |predicted - true| / true objects (NTrack's
    measure), predicted objects being result ids seen in >= --min-track-length frames, and
    the objects counted twice, missed and false (each counted id matched to the true object
    it overlaps, IoU > 0.5, in most of its frames). A <seq>.counted.txt beside <seq>.txt (the
    counting stage of `croptrack track`) is scored too, as row <seq>.counted, each of its ids
    counted. Where every sequence has its det/det.txt, column `unseen` gives the true objects
    no detection covers (IoU > 0.5) in any frame: no tracker can count them, and `missed`
    holds them too.
    """
    from rich.console import Console
    from rich.measure import Measurement

    # NumPy, TrackEval and SciPy: not at import (fast --help)
    from croptrack.eval import COMBINED, COUNT_KEYS, count_sequences, evaluate, unseen_sequences
    from croptrack.eval.keys import COUNTED
    from croptrack.files import atomic_write_text

    check_outputs({"--json": json_out, "--csv": csv_out, "--counts": counts_out}, gt, results)
    names = [s.strip() for s in seqs.split(",") if s.strip()] if seqs else None
    scores = evaluate(gt, results, names)
    scored = [s for s in scores if s != COMBINED]
    counts = count_sequences(gt, results, scored, min_track_length)
    counted = [s for s in scored if (results / f"{s}{COUNTED}").is_file()]
    if counted:  # the counting stage's files: every id of them is one counted object
        scores = _with_counted(scores, evaluate(gt, results, counted, suffix=COUNTED))
        counts = _with_counted(counts, count_sequences(gt, results, counted, 1, suffix=COUNTED))
    count_keys, unseen = COUNT_KEYS, unseen_sequences(gt, scored)
    if unseen is not None:  # the floor under `missed` that the detections set
        unseen[f"{COMBINED}{_COUNTED_ROW}"] = sum(unseen[s] for s in counted)
        count_keys = (*COUNT_KEYS, "unseen")
        counts = {
            seq: {**row, "unseen": unseen.get(seq, unseen.get(seq.removesuffix(_COUNTED_ROW)))}
            for seq, row in counts.items()
        }
    console, table, count_table = Console(), _table(scores), _table(counts, count_keys)
    # never squeeze numbers into ellipses: let a wide table overflow a narrow terminal
    natural = Measurement.get(console, console.options.update_width(10_000), table).maximum
    if natural > console.width:
        console = Console(width=natural)
    console.print(table)
    console.print(count_table)
    if unseen is not None:
        console.print("unseen: true objects no detection of det/det.txt covers; missed holds them")
    if json_out is not None:
        atomic_write_text(json_out, json.dumps(scores, indent=2) + "\n")
    if csv_out is not None:
        atomic_write_text(csv_out, _csv_text(scores))
    if counts_out is not None:
        atomic_write_text(counts_out, _csv_text(counts, count_keys))


def register(app: typer.Typer) -> None:
    """Add `croptrack eval` to the app."""
    app.command("eval")(eval_command)
