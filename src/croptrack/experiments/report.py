"""Experiment summaries and how they are shown: Markdown and CSV tables, the paper's plots,
and docs/results.md assembled from the summaries (so the document is rebuilt, not edited)."""

from __future__ import annotations

import csv
import io
import json
import os
import platform
import shlex
from dataclasses import asdict, dataclass, field
from importlib import metadata
from pathlib import Path
from typing import TYPE_CHECKING, Any

from croptrack.experiments.trackers import LIVE
from croptrack.files import atomic_write_text
from croptrack.paper import (  # the reports' columns
    PAPER_DELTAS,
    PAPER_NAMES,
    PAPER_TABLE1,
    TABLE1_KEYS,
)

if TYPE_CHECKING:
    from matplotlib.figure import Figure

TABLE_KEYS = ("HOTA", "MOTA", "AssA", "IDF1", "IDP", "IDsw", "Frag", "CountErr", "double", "missed")
NOISE_KEYS = ("HOTA", "MOTA", "AssA", "IDF1", "IDsw", "Frag")
LOWER_IS_BETTER = {"IDsw", "Frag", "CountErr", "double", "missed"}
FIELD_KEYS = ("HOTA", "IDF1", "IDsw", "CountErr")  # the field-video summary's columns
MERGED_JOIN = "` and `"  # between the commands of runs merged into one section
PACKAGES = ("croptrack", "trackeval", "numpy", "onnxruntime", "trackers", "boxmot", "dask")


# What every report says about the comparison itself (it holds whatever was installed).
METHOD_NOTES = """\
How to read these tables: every tracker gets the same det.txt detections and, where it takes
them, the same cached features (BoxMOT's BoT-SORT, StrongSORT and DeepOCSORT receive them as
embeddings; no Re-ID weights are loaded) and, when the sequences have images, the same frames.
Trackers with camera-motion compensation (roboflow BoT-SORT, BoxMOT BoT-SORT, DeepOCSORT and
StrongSORT, each with its package's method) run it exactly when frames are given, and without
it on detections alone; each experiment's "Frames:" note says which. Scores are TrackEval's
(HOTA family averaged over alphas; CLEAR and Identity at IoU 0.5), combined over sequences.
IDsw and Frag are lower-is-better. The paper's other baselines, AgriSORT, PineSORT, FastTracker
and NTrack, have no PyPI package: they are reimplemented on croptrack's engine from their papers
and public code (presets `agrisort`, `pinesort`, `ntrack`, `fasttracker`).
"""


@dataclass
class Summary:
    """One experiment's result: a row per tracker (and noise level), as docs/results.md needs."""

    kind: str
    title: str
    dataset: str
    command: str
    embedder: str
    sequences: list[str]
    rows: list[dict[str, Any]]
    feature_ms_per_frame: float = 0.0
    features_computed: int = 0
    paper: str | None = None  # key of PAPER_DELTAS for the comparison sentence
    plot: str | None = None  # file name of the plot in the run folder
    notes: list[str] = field(default_factory=list)

    def save(self, folder: Path) -> None:
        atomic_write_text(folder / "summary.json", json.dumps(asdict(self), indent=1) + "\n")

    @classmethod
    def load(cls, folder: Path) -> Summary:
        return cls(**json.loads((folder / "summary.json").read_text()))


def versions() -> dict[str, str]:
    """Versions of Python and the packages the numbers depend on ('-' if not installed)."""
    out = {"python": platform.python_version()}
    for name in PACKAGES:
        try:
            out[name] = metadata.version(name)
        except metadata.PackageNotFoundError:
            out[name] = "-"
    return out


def _cell(value: Any) -> str:
    if isinstance(value, float):
        return f"{value:.2f}"
    return str(value)


def markdown_table(rows: list[dict[str, Any]], columns: list[str]) -> str:
    """A GitHub Markdown table of `columns` of each row."""
    lines = ["| " + " | ".join(columns) + " |", "|" + "---|" * len(columns)]
    lines += ["| " + " | ".join(_cell(r.get(c, "")) for c in columns) + " |" for r in rows]
    return "\n".join(lines) + "\n"


def csv_text(rows: list[dict[str, Any]], columns: list[str]) -> str:
    buf = io.StringIO()
    writer = csv.writer(buf, lineterminator="\n")
    writer.writerow(columns)
    writer.writerows([[r.get(c, "") for c in columns] for r in rows])
    return buf.getvalue()


def columns(summary: Summary) -> list[str]:
    """Table columns: tracker (and level), the paper's metrics, then ms per frame."""
    lead = ["tracker", "level"] if summary.kind == "noise" else ["tracker"]
    return [*lead, *TABLE_KEYS, "ms/frame"]


def bubble_plot(rows: list[dict[str, Any]], path: Path, title: str) -> None:
    """The paper's bubble plot: AssA (x) vs IDP (y), marker area growing with HOTA.

    Trackers are numbered on the markers and named in the legend (names would overlap where
    trackers score alike); the right panel zooms on those within 5 HOTA of the best.
    """
    from matplotlib import colormaps

    fig = _figure(figsize=(12, 5), dpi=110)
    axes = fig.subplots(1, 2, width_ratios=(1, 1))
    best = max(r["HOTA"] for r in rows)
    colours = colormaps["tab20"].colors
    for panel, ax in enumerate(axes):
        shown = [(i, r) for i, r in enumerate(rows) if panel == 0 or r["HOTA"] >= best - 5]
        for i, r in shown:
            size = 0.003 * r["HOTA"] ** 2 * (40 if panel == 0 else 70)
            label = f"{i + 1} {r['tracker']} (HOTA {r['HOTA']:.1f})" if panel == 0 else None
            ax.scatter(r["AssA"], r["IDP"], s=size, alpha=0.5, color=colours[i % 20], label=label)
            ax.annotate(str(i + 1), (r["AssA"], r["IDP"]), fontsize=8, ha="center", va="center")
        ax.set_xlabel("AssA")
        ax.set_ylabel("IDP")
        ax.grid(alpha=0.3)
        ax.margins(0.12)
        ax.set_title(
            "all trackers" if panel == 0 else "zoom: within 5 HOTA of the best", fontsize=9
        )
    fig.legend(loc="center right", fontsize=7, markerscale=0.4, frameon=False)
    fig.suptitle(f"{title} (marker size ~ HOTA)", fontsize=10)
    fig.tight_layout(rect=(0, 0, 0.78, 1))
    fig.savefig(path)


def noise_plot(rows: list[dict[str, Any]], path: Path, title: str) -> None:
    """The paper's 6-panel figure: each metric against noise level A-D, a line per tracker."""
    fig = _figure(figsize=(10, 5.6), dpi=110)
    axes = fig.subplots(2, 3)
    trackers = list(dict.fromkeys(r["tracker"] for r in rows))
    levels = sorted({r["level"] for r in rows})
    for ax, key in zip(axes.flat, NOISE_KEYS, strict=True):
        for t in trackers:
            by_level = {r["level"]: r[key] for r in rows if r["tracker"] == t}
            ax.plot(levels, [by_level[lv] for lv in levels], marker="o", label=t)
        ax.set_title(key, fontsize=10)
        ax.grid(alpha=0.3)
    axes[1, 0].set_xlabel("noise level")
    axes[0, 0].legend(fontsize=8)
    fig.suptitle(title, fontsize=11)
    fig.tight_layout()
    fig.savefig(path)


def _figure(**kwargs: Any) -> Figure:
    """A figure outside pyplot: `savefig` renders it with its own Agg canvas, so drawing a plot
    neither needs nor switches a backend (a user's notebook backend is left alone), and no
    figure is left open in pyplot's registry."""
    from matplotlib.figure import Figure  # not at import: matplotlib is slow to load

    return Figure(**kwargs)


def _delta(a: float, b: float) -> str:
    d = a - b
    return f"{d:+.0f}" if float(a).is_integer() and float(b).is_integer() else f"{d:+.2f}"


def verdict(rows: list[dict[str, Any]], ours: str, base: str, paper: str | None) -> str:
    """Plain words: where `ours` beats `base` and where not, beside the paper's deltas."""
    a = next((r for r in rows if r["tracker"] == ours), None)
    b = next((r for r in rows if r["tracker"] == base), None)
    if a is None or b is None:
        return ""
    keys = [k for k in TABLE_KEYS if k in a and k in b]
    better = [k for k in keys if (a[k] < b[k] if k in LOWER_IS_BETTER else a[k] > b[k])]
    worse = [k for k in keys if (a[k] > b[k] if k in LOWER_IS_BETTER else a[k] < b[k])]
    deltas = ", ".join(f"{k} {_delta(a[k], b[k])}" for k in keys)
    text = f"**{ours} vs {base}**: {deltas}. "
    text += f"Better on {', '.join(better) or 'nothing'}; worse on {', '.join(worse) or 'nothing'}."
    if paper in PAPER_DELTAS:
        p = PAPER_DELTAS[paper]
        text += (
            " Paper (" + paper + "): " + ", ".join(f"{k} {p[k]:+g}" for k in keys if k in p) + "."
        )
    return text


def portable_command(command: str) -> str:
    """`command` with every absolute path made relative to the current folder: a report is
    published, and must not show the machine it was made on. Merged runs' commands (joined by
    "` and `") are each rewritten; `A+B` run specs and `--option=PATH` words too."""
    parts = command.split(MERGED_JOIN)
    return MERGED_JOIN.join(shlex.join(map(_portable_word, shlex.split(p))) for p in parts)


def _portable_word(word: str) -> str:
    key, eq, value = word.partition("=") if word.startswith("--") else ("", "", word)
    return key + eq + "+".join(map(_portable_path, value.split("+")))


def _portable_path(text: str) -> str:
    if not os.path.isabs(text):
        return text
    try:
        return os.path.relpath(text)
    except ValueError:  # another drive (Windows): no relative path exists
        return Path(text).name


def section(summary: Summary, image: str | None) -> str:
    """The Markdown section of one experiment."""
    cols = columns(summary)
    out = [f"### {summary.title}\n"]
    out.append(f"`{portable_command(summary.command)}`  \n")
    out.append(
        f"Data: {_portable_path(summary.dataset)} ({len(summary.sequences)} sequences); embedder "
        f"`{summary.embedder}`; features computed for {summary.features_computed} sequences "
        f"this run ({summary.feature_ms_per_frame:.1f} ms/frame; 0 = all from the cache). "
        "ms/frame is the tracking loop alone, same run, same machine.\n"
    )
    out.append(markdown_table(summary.rows, cols))
    if summary.kind == "noise":
        for level in sorted({r["level"] for r in summary.rows}):
            rows = [r for r in summary.rows if r["level"] == level]
            paper = f"noise {level}" if summary.paper else None
            out.append(f"- level {level}: " + verdict(rows, "croptrack", "bytetrack", paper))
        out.append("")
    elif summary.kind == "association":
        out.append(verdict(summary.rows, "croptrack", "hungarian", None) + "\n")
    else:
        out.append(verdict(summary.rows, "croptrack", "bytetrack", summary.paper) + "\n")
        if any(r["tracker"] == "default" for r in summary.rows):
            out.append(verdict(summary.rows, "default", "croptrack", None) + "\n")
    out += [f"{n}\n" for n in summary.notes]
    if image:
        out.append(f"![{summary.title}]({image})\n")
    return "\n".join(out)


def draw_plot(summary: Summary, path: Path) -> None:
    """The experiment's figure (bubble plot or noise panels) drawn from its summary."""
    if summary.kind == "noise":
        noise_plot(summary.rows, path, summary.title)
    else:
        bubble_plot(summary.rows, path, summary.title)


def write_outputs(summary: Summary, folder: Path) -> None:
    """The run folder's figure, table.md, table.csv and summary.json."""
    if summary.plot:
        draw_plot(summary, folder / summary.plot)
    cols = columns(summary)
    atomic_write_text(folder / "table.csv", csv_text(summary.rows, cols))
    atomic_write_text(folder / "table.md", section(summary, summary.plot))
    summary.save(folder)


def load_run(spec: Path) -> tuple[Summary, str]:
    """A run folder's summary with each tracker's count error added from its result files;
    `A+B` (run folders joined by '+', e.g. our presets and the peers run separately on one
    dataset) merges their rows into one table. Returns the summary and a name for its plot."""
    folders = [Path(part) for part in str(spec).split("+")]
    parts = [Summary.load(f) for f in folders]
    first = parts[0]
    if any(p.dataset != first.dataset or p.kind != first.kind for p in parts[1:]):
        raise ValueError(f"{spec}: merged runs must be of one kind on one dataset")
    rows = [
        _with_count(r, folder, p) for folder, p in zip(folders, parts, strict=True) for r in p.rows
    ]
    notes = list(dict.fromkeys(n for p in parts for n in p.notes))
    merged = Summary(
        **{
            **asdict(first),
            "rows": rows,
            "notes": notes,
            "paper": next((p.paper for p in parts if p.paper), None),
            "command": MERGED_JOIN.join(p.command for p in parts),
        }
    )
    return merged, folders[0].name


def _with_count(row: dict[str, Any], folder: Path, summary: Summary) -> dict[str, Any]:
    """The row with `CountErr` (NTrack's |counted - true| / true, tracks of at least the default
    minimum length), double and missed computed from the run's result files, if it lacks them."""
    if "missed" in row or summary.kind != "compare":
        return row
    from croptrack.eval import DEFAULT_MIN_TRACK_LENGTH
    from croptrack.eval.counting import count_sequences

    results = folder / "results" / str(row["tracker"]).replace(":", "-")
    if not results.is_dir():
        return row
    counts = count_sequences(summary.dataset, results, summary.sequences, DEFAULT_MIN_TRACK_LENGTH)
    return {**row, **{k: counts["COMBINED"][k] for k in ("CountErr", "double", "missed")}}


LIVE_DEFAULT = f"default{LIVE}"  # the default as a live loop runs it


def field_summary(summaries: list[Summary], ours: str = "default") -> str:
    """One line per compare run: `ours` against the best peer (external tracker) on each of
    FIELD_KEYS, and whether it is at least as good."""
    head = ["set", *(f"{ours} {k}" for k in FIELD_KEYS), *(f"best peer {k}" for k in FIELD_KEYS)]
    lines = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    for s in summaries:
        mine = next((r for r in s.rows if r["tracker"] == ours), None)
        peers = [r for r in s.rows if ":" in str(r["tracker"])]
        if mine is None or not peers:
            continue
        cells, best_cells = [s.title], []
        for k in FIELD_KEYS:
            pick = min if k in LOWER_IS_BETTER else max
            best = pick(peers, key=lambda r, k=k: r.get(k, float("nan")))
            won = mine[k] <= best[k] if k in LOWER_IS_BETTER else mine[k] >= best[k]
            cells.append(("**" + _cell(mine[k]) + "**") if won else _cell(mine[k]))
            best_cells.append(f"{_cell(best[k])} ({best['tracker']})")
        lines.append("| " + " | ".join(cells + best_cells) + " |")
    return "\n".join(lines) + "\n"


def table1(summary: Summary, ours: tuple[str, ...] = ("default",)) -> str:
    """The paper's Table 1 shape for one compare run: a row per method of the paper that was run
    (then `ours`), our scores and, where the run names a dataset of the table (`--paper`), the
    paper's scores of the same method beside them; "" if fewer than two methods were run."""
    by_name = {str(r["tracker"]): r for r in summary.rows}
    methods = [m for m in (*PAPER_NAMES, *ours) if m in by_name]
    if sum(m in PAPER_NAMES for m in methods) < 2:
        return ""
    paper = PAPER_TABLE1.get(summary.paper or "", {})
    head = ["method", *TABLE1_KEYS]
    if paper:
        head += [f"paper {k}" for k in TABLE1_KEYS]
    lines = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    for m in methods:
        cells = [f"{PAPER_NAMES.get(m, m)} (`{m}`)"]
        cells += [_cell(by_name[m].get(k, "")) for k in TABLE1_KEYS]
        if paper:
            cells += [_cell(paper[m][k]) if m in paper else "" for k in TABLE1_KEYS]
        lines.append("| " + " | ".join(cells) + " |")
    source = f"; paper: {summary.paper}, the paper's Table 1" if paper else ""
    return f"**{summary.title}**{source}\n\n" + "\n".join(lines) + "\n"


def write_report(
    runs: list[Path], out: Path, images: Path, *, preamble: str = "", command: str = ""
) -> None:
    """docs/results.md from run folders (`A+B` merges runs of one dataset): versions, a
    field-video summary of the compare runs, each section, plots copied to `images`."""
    lines = ["# Results\n", "<!-- generated by `croptrack experiment report`; do not edit -->\n"]
    if command:
        lines.append(f"Generated by `{portable_command(command)}`.\n")
    v = versions()
    lines.append("Versions: " + ", ".join(f"{k} {val}" for k, val in v.items()) + ".\n")
    lines.append(METHOD_NOTES)
    if preamble:
        lines.append(preamble.rstrip() + "\n")
    images.mkdir(parents=True, exist_ok=True)
    loaded = [load_run(spec) for spec in runs]
    compares = [s for s, _ in loaded if s.kind == "compare"]
    if any(any(":" in str(r["tracker"]) for r in s.rows) for s in compares):
        lines.append(
            "## Field video: the default configuration against the best peer\n\n"
            "Bold: the default is at least as good as the best of the external trackers "
            "(roboflow `trackers` and BoxMOT) on that metric; the best peer is named per metric. "
            "CountErr is |counted - true| / true with tracks of at least 5 frames (every id "
            "of `default.counted`, the counting stage's file); double and missed count the "
            "objects counted twice and not at all, each counted id matched to the true object "
            "it overlaps (IoU > 0.5) in most of its frames.\n"
        )
        lines.append(field_summary(compares))
        if any(any(r["tracker"] == LIVE_DEFAULT for r in s.rows) for s in compares):
            lines.append(
                "The same for the library's front door, your own loop (`CropTrack.update` frame "
                "by frame, `track_stream(..., hold_back=False)`: nothing held back, an id from its "
                "second match; `default@live` in `experiment compare`):\n"
            )
            lines.append(field_summary(compares, ours=LIVE_DEFAULT))
    tables = [t for t in (table1(s) for s in compares) if t]
    if tables:
        lines.append(
            "## The paper's Table 1: CropTrack against the agricultural trackers\n\n"
            "Each method is a preset of croptrack's engine (`src/croptrack/presets/`, each "
            "file names its source and departures), run on the same detections, frames and "
            "features as every other tracker. Beside the rendered cotton and grapes runs stand "
            "the paper's figures for the same method on TexCot22 and AgriSORT-Grapes: other "
            "videos and another detector, so compare the order of the methods, not the "
            "values.\n"
        )
        lines += tables
    for summary, name in loaded:
        image = None
        if summary.plot:
            target = images / f"results-{name}.png"
            draw_plot(summary, target)
            image = os.path.relpath(target, out.parent)
        lines.append(section(summary, image))
    atomic_write_text(out, "\n".join(lines))
