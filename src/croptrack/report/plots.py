"""The report's plots as PNG bytes (Matplotlib's Agg canvas through `Figure`, no pyplot: no
display, no global state, safe on worker threads)."""

from __future__ import annotations

import io
from collections.abc import Mapping, Sequence
from typing import TYPE_CHECKING

import numpy as np

from croptrack.report.data import TrackTable

if TYPE_CHECKING:
    from matplotlib.figure import Figure

DPI = 100
SHORT_COLOUR = "#b0b0b0"


def figure(width: float, height: float, *, bottom: float = 0.55) -> Figure:
    """A new figure with fixed margins in inches (a constrained layout costs more than the
    plot); Matplotlib is imported here, not with the package (every run imports it)."""
    from matplotlib.figure import Figure

    fig = Figure(figsize=(width, height))
    fig.subplots_adjust(
        left=0.8 / width, right=1 - 0.2 / width, top=1 - 0.35 / height, bottom=bottom / height
    )
    return fig


def png(fig: Figure) -> bytes:
    """The figure as PNG bytes."""
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=DPI)
    return buf.getvalue()


def class_colours(classes: Sequence[str]) -> dict[str, str]:
    """One tab10 colour per class, in sorted order (so a class keeps its colour across pages)."""
    palette = [f"C{i % 10}" for i in range(len(classes))]
    return dict(zip(sorted(classes), palette, strict=True))


def count_curves(curves: Mapping[str, np.ndarray]) -> bytes:
    """Objects counted up to each frame, one line per curve (the tracks, a counting stage, the
    truth)."""
    fig = figure(8, 3)
    ax = fig.subplots()
    for label, curve in curves.items():
        style = "k--" if label.startswith("ground truth") else "-"
        ax.plot(np.arange(1, len(curve) + 1), curve, style, label=f"{label}: {int(curve[-1])}")
    ax.set(xlabel="frame", ylabel="objects counted", title="Cumulative count")
    ax.grid(alpha=0.3)
    ax.legend(loc="upper left")
    return png(fig)


def per_frame(tracks: np.ndarray, new: np.ndarray, motion: np.ndarray) -> bytes:
    """Tracks, new ids and the apparent (camera) motion per frame, on one frame axis."""
    fig = figure(8, 4.2)
    axes = fig.subplots(3, 1, sharex=True, gridspec_kw={"hspace": 0.12})
    frames = np.arange(1, len(tracks) + 1)
    axes[0].plot(frames, tracks, color="C0")
    axes[0].set_ylabel("tracks")
    axes[1].stairs(new, np.arange(len(new) + 1) + 0.5, fill=True, color="C3")
    axes[1].set_ylabel("new ids")
    if len(new) > 1 and new[0] > 2 * max(new[1:].max(), 1):  # frame 1: every object is new
        axes[1].set_ylim(0, 1.3 * max(new[1:].max(), 1))
        axes[1].annotate(f"frame 1: {new[0]}", (0.01, 0.8), xycoords="axes fraction")
    axes[2].plot(frames, motion, color="C2")
    axes[2].set_ylabel("motion px")
    axes[2].set_xlabel("frame")
    axes[0].set_title("Per frame: tracks, new ids, median shift of the tracked boxes")
    for ax in axes:
        ax.grid(alpha=0.3)
    return png(fig)


def timeline(
    table: TrackTable, min_length: int, merged: Mapping[int, int], colours: Mapping[str, str]
) -> bytes:
    """One line per track from its first to its last frame, coloured by class; tracks shorter
    than `min_length` (not counted) grey and thin, tracks merged into one object joined by a
    dotted line to the next piece (they are drawn next to each other)."""
    n = len(table.ids)
    group = np.array([merged.get(int(t), -1 - i) for i, t in enumerate(table.ids)])
    group_start = {g: table.first[group == g].min() for g in np.unique(group)}
    order = np.lexsort((table.first, [group_start[g] for g in group]))
    y = np.empty(n, dtype=int)
    y[order] = np.arange(n)
    height = float(np.clip(1.6 + 0.025 * n, 2.5, 9))
    fig = figure(8, height)
    width = float(np.clip(0.5 * (height - 1) * 72 / max(n, 1), 0.4, 6))  # half a row, in points
    ax = fig.subplots()
    short = table.length < min_length
    colour = [
        SHORT_COLOUR if s else colours.get(c, "k")
        for s, c in zip(short, table.classes, strict=True)
    ]
    ax.hlines(
        y, table.first, table.last, colors=colour, linewidth=np.where(short, width / 2, width)
    )
    single = table.first == table.last
    ax.scatter(table.first[single], y[single], s=4, c=np.array(colour, dtype=object)[single])
    # merged pieces are drawn in consecutive rows: join each to the next of its object
    a = order[:-1][(group[order[:-1]] >= 0) & (group[order[:-1]] == group[order[1:]])]
    b = order[1:][(group[order[:-1]] >= 0) & (group[order[:-1]] == group[order[1:]])]
    gaps = np.full(len(a), np.nan)
    xs = np.column_stack([table.last[a], table.first[b], gaps]).ravel()
    ys = np.column_stack([y[a], y[b], gaps]).ravel()
    ax.plot(xs, ys, "k:", linewidth=1)
    ax.plot(table.last[a], y[a], "k|", markersize=6)
    from matplotlib.lines import Line2D

    handles = [Line2D([], [], color=c, linewidth=3, label=f"class {k}") for k, c in colours.items()]
    handles.append(
        Line2D([], [], color=SHORT_COLOUR, linewidth=1.5, label=f"< {min_length} frames")
    )
    if merged:
        handles.append(Line2D([], [], color="k", linestyle=":", label="merged into one object"))
    ax.legend(handles=handles, loc="lower right", fontsize="small")
    ax.set(xlabel="frame", ylabel="track (by first frame)", title=f"Track timeline: {n} tracks")
    ax.set_ylim(n, -1)
    ax.grid(axis="x", alpha=0.3)
    return png(fig)


def counts_per_video(counts: Mapping[str, Mapping[str, int]], classes: Sequence[str]) -> bytes:
    """Stacked bars: each video's objects per class."""
    names = list(counts)
    rotate = len(names) > 6 or max(map(len, names), default=0) > 12
    height = float(np.clip(2 + 0.12 * len(names), 3, 6))
    fig = figure(8, height, bottom=0.4 + (0.07 * max(map(len, names), default=0) if rotate else 0))
    ax = fig.subplots()
    x = np.arange(len(names))
    bottom = np.zeros(len(names))
    for cls, colour in class_colours(classes).items():
        heights = np.array([counts[n].get(cls, 0) for n in names], dtype=float)
        ax.bar(x, heights, bottom=bottom, color=colour, label=f"class {cls}")
        bottom += heights
    ax.set_xticks(x, names, rotation=45 if rotate else 0, ha="right" if rotate else "center")
    ax.set(ylabel="objects counted", title="Objects counted per video")
    ax.grid(axis="y", alpha=0.3)
    if classes:
        ax.legend(fontsize="small")
    return png(fig)
