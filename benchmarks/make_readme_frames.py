"""Render one frame of each synthetic preset with its ground-truth boxes for the README.

    .venv/bin/python benchmarks/make_readme_frames.py [--out docs/images] [--seed 0] [--frame 40]

Writes synth-cotton.png and synth-grapes.png (default 960x540 size, difficulty 0.5). Box
colours follow the track id; boxes drawn dashed are less than 60 % visible.
"""

from __future__ import annotations

import argparse
import tempfile
from pathlib import Path

import cv2
import numpy as np

from croptrack.data.synth import render_sequence
from croptrack.io.mot import read_gt


def id_colour(track_id: int) -> tuple[int, int, int]:
    """A stable, saturated BGR colour per id."""
    hue = (track_id * 47) % 180
    bgr = cv2.cvtColor(np.uint8([[[hue, 220, 255]]]), cv2.COLOR_HSV2BGR)[0, 0]
    return int(bgr[0]), int(bgr[1]), int(bgr[2])


def draw_boxes(img: np.ndarray, rows: np.ndarray) -> np.ndarray:
    """Ground-truth boxes with id labels; partly hidden objects get a dashed outline."""
    out = img.copy()
    for frame_row in rows:
        tid = int(frame_row[1])
        x, y, w, h = (int(round(v)) for v in frame_row[2:6])
        colour = id_colour(tid)
        if frame_row[8] >= 0.6:
            cv2.rectangle(out, (x, y), (x + w, y + h), colour, 2)
        else:
            corners = [(x, y), (x + w, y), (x + w, y + h), (x, y + h)]
            for (ax, ay), (bx, by) in zip(corners, corners[1:] + corners[:1], strict=True):
                n = max(2, int(np.hypot(bx - ax, by - ay) // 6))
                for k in range(0, n, 2):
                    p = (int(ax + (bx - ax) * k / n), int(ay + (by - ay) * k / n))
                    q = (int(ax + (bx - ax) * (k + 1) / n), int(ay + (by - ay) * (k + 1) / n))
                    cv2.line(out, p, q, colour, 2)
        cv2.putText(
            out,
            str(tid),
            (x + 2, max(y - 4, 10)),
            cv2.FONT_HERSHEY_SIMPLEX,
            0.4,
            colour,
            1,
            cv2.LINE_AA,
        )
    return out


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", type=Path, default=Path("docs/images"))
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--frame", type=int, default=40, help="frame number, 1..300")
    args = parser.parse_args()
    args.out.mkdir(parents=True, exist_ok=True)
    with tempfile.TemporaryDirectory() as tmp:
        for preset in ("cotton", "grapes"):
            seq = render_sequence(preset, tmp, seed=args.seed)  # default benchmark sequence
            img = cv2.imread(str(seq / "img1" / f"{args.frame:06d}.jpg"))
            gt = read_gt(seq / "gt" / "gt.txt")
            path = args.out / f"synth-{preset}.png"
            cv2.imwrite(str(path), draw_boxes(img, gt[gt[:, 0] == args.frame]))
            print(f"wrote {path}")


if __name__ == "__main__":
    main()
