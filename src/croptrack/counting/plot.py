"""counts.png: the running count of a sequence, objects counted per class against the frame.

Drawn with Matplotlib's Agg canvas on a Figure of its own (no pyplot: no global state, no
display needed, safe on worker threads), returned as PNG bytes for an atomic write.
"""

from __future__ import annotations

import io
from collections.abc import Mapping

import numpy as np

__all__ = ["running_count_png"]


def running_count_png(
    frames: np.ndarray, counts: Mapping[str, np.ndarray], min_track_length: int
) -> bytes:
    """PNG of `counts[label][i]` objects counted by `frames[i]` (steps), one line per class and
    their total where there are several classes."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure
    from matplotlib.ticker import MaxNLocator

    fig = Figure(figsize=(8, 4), dpi=100)  # fixed margins: a layout engine costs twice the draw
    FigureCanvasAgg(fig)
    ax = fig.subplots()
    fig.subplots_adjust(left=0.09, right=0.98, bottom=0.12, top=0.92)
    for label, n in counts.items():
        ax.step(frames, n, where="post", label=f"{label} ({n[-1]})")
    if len(counts) > 1:
        total = np.sum(list(counts.values()), axis=0)
        ax.step(frames, total, "k", where="post", label=f"all ({total[-1]})")
    ax.set_xlabel("frame")
    ax.set_ylabel("objects counted")
    ax.set_title(f"Running count (an id counts once seen in {min_track_length} frames)")
    ax.set_xlim(left=0, right=max(1, int(frames[-1])))
    ax.set_ylim(bottom=0)
    ax.yaxis.set_major_locator(MaxNLocator(integer=True))  # objects: whole numbers
    if counts:
        ax.legend(loc="lower right", title="class (objects)")  # below curves that only rise
    else:
        ax.text(0.5, 0.5, "no object counted", ha="center", va="center", transform=ax.transAxes)
    buf = io.BytesIO()
    fig.savefig(buf, format="png", metadata={"Software": None})
    return buf.getvalue()
