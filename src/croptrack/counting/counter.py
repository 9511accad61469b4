"""The counting stage for your own loop: fed what `CropTrack.update` gives frame by frame, it
counts the objects over the whole video at the end.

`croptrack track` runs the stage on its files; a robot's loop has only the tracker's output.
A count needs the whole video (a fruit seen again after a leaf hid it, under a new id, is one
fruit), so the counter keeps the rows, which grow with the tracks and nothing else, and runs
`count_objects` when asked.
"""

from __future__ import annotations

import math

import numpy as np

from croptrack.counting.config import CountingConfig
from croptrack.counting.looks import LOOK_DIM, looks_of
from croptrack.counting.stitch import count_objects
from croptrack.counting.tables import ClassCounter
from croptrack.errors import ConfigError
from croptrack.io.mot import mot_rows, xyxy_to_tlwh

__all__ = ["ObjectCounter"]


class ObjectCounter:
    """One count per object from your own loop's tracks: `update` each frame, then `objects()`
    (one id per object, MOT rows) or `counts()` (objects per class) at the end.

    `frame_rate` is the video's: the stage's gates are in seconds (how long an object may be
    hidden). Give `update` each frame's detections too, as you gave them to the tracker, and the
    stage also counts the objects the tracker never confirmed (a fruit glimpsed in a few frames)
    and tells a noisy detector's false boxes by their scores; give them every frame or never.
    With the frame's `image` as well, it weighs how each detection looks (a colour histogram,
    about 1 ms a frame): a leaf does not look like a fruit, and two ends of one fruit look alike.
    """

    def __init__(self, frame_rate: float, config: CountingConfig | None = None) -> None:
        if not (
            isinstance(frame_rate, int | float) and math.isfinite(frame_rate) and frame_rate > 0
        ):
            raise ConfigError(f"frame_rate must be a number > 0, got {frame_rate!r}")
        self.frame_rate = float(frame_rate)
        self.config = config if config is not None else CountingConfig()
        self.reset()

    def reset(self) -> None:
        """Forget every frame: a new video."""
        self._tracks: list[tuple[int, np.ndarray]] = []  # (frame, its tracks as update gave them)
        self._dets: list[np.ndarray] | None = None  # None until the first frame says
        self._looks: list[np.ndarray | None] = []  # each frame's detections' (None: no image)
        self._frame = 0
        self._objects: np.ndarray | None = None

    @property
    def frame(self) -> int:
        """The last frame counted (0: none yet)."""
        return self._frame

    def update(
        self,
        tracks: np.ndarray,
        detections: np.ndarray | None = None,
        frame: int | None = None,
        image: np.ndarray | None = None,
    ) -> None:
        """Add one frame: `tracks` (M, 8) x1, y1, x2, y2, id, score, cls, det_index as
        `CropTrack.update` returns them; `detections` (N, 5|6) x1, y1, x2, y2, score[, cls], the
        rows that update was given (det_index names them); `frame` its number (default: the
        one after the last, from 1); `image` the BGR frame (with `detections`). Frames come in
        order, each once."""
        frame = self._frame + 1 if frame is None else frame
        if (
            isinstance(frame, bool)
            or not isinstance(frame, int | np.integer)
            or frame <= self._frame
        ):
            raise ValueError(f"frame must be a whole number after {self._frame}, got {frame!r}")
        tracks = np.array(tracks, dtype=np.float64)  # a copy: the caller may reuse its array
        if tracks.size == 0:
            tracks = tracks.reshape(0, 8)
        if tracks.ndim != 2 or tracks.shape[1] != 8:
            raise ValueError(
                f"frame {frame}: tracks must be (M, 8) as update returns, got {tracks.shape}"
            )
        given = detections is not None
        if self._frame and (self._dets is not None) != given:
            raise ValueError(
                f"frame {frame}: detections given {'now' if given else 'before'} but not "
                f"{'before' if given else 'now'}: give them every frame (np.empty((0, 6)) where "
                "there are none) or never"
            )
        if image is not None and detections is None:
            raise ValueError(
                f"frame {frame}: an image weighs the detections' looks: give those too"
            )
        if detections is not None:  # checked (and looked at) before anything is kept
            rows = _det_rows(int(frame), detections, tracks[:, 7])
            looks = looks_of(image, rows[:, 1:5]) if image is not None and len(rows) else None
            self._dets = self._dets if self._dets is not None else []
            self._dets.append(rows)
            self._looks.append(looks)
        self._frame = int(frame)
        if len(tracks):
            self._tracks.append((self._frame, tracks))
        self._objects = None

    def objects(self) -> np.ndarray:
        """The counting stage's rows of the frames so far (K, 10) frame, id, x, y, w, h, score,
        -1, -1, -1, sorted by frame then id: every id one object, kept from its first track."""
        if self._objects is None:
            rows = np.concatenate([np.empty((0, 10)), *(mot_rows(f, t) for f, t in self._tracks)])
            det_index = np.concatenate([np.empty(0), *(t[:, 7] for _, t in self._tracks)])
            self._objects = count_objects(
                rows,
                frame_rate=self.frame_rate,
                detections=self._det_table(),
                config=self.config,
                last_frame=self._frame or None,
                looks=self._look_table(),
                det_index=det_index,
            )
        return self._objects

    def _det_table(self) -> np.ndarray | None:
        """The detections so far as det.txt rows (frame, -1, x, y, w, h, score, -1, -1, -1)."""
        if not self._dets:
            return None
        kept = np.concatenate(self._dets)
        table = np.full((len(kept), 10), -1.0)
        table[:, [0, 2, 3, 4, 5, 6]] = kept
        return table

    def _look_table(self) -> np.ndarray | None:
        """Each detection's look (NaN where its frame came without an image); None: none had
        one."""
        if all(looks is None for looks in self._looks):
            return None
        table = np.full((sum(len(d) for d in self._dets or []), LOOK_DIM), np.nan, np.float32)
        at = 0
        for dets, looks in zip(self._dets or [], self._looks, strict=True):
            if looks is not None:
                table[at : at + len(dets)] = looks
            at += len(dets)
        return table

    def counts(self) -> dict[int, int]:
        """{class: objects counted}, each object by its track's most common class."""
        classes = ClassCounter()  # fed here, not per frame: a run's sink never asks
        for _, tracks in self._tracks:
            classes.update(tracks)
        return classes.classes_of(np.unique(self.objects()[:, 1]).tolist())

    @property
    def total(self) -> int:
        """Objects counted, of every class."""
        return len(np.unique(self.objects()[:, 1]))


def _det_rows(frame: int, detections: np.ndarray, named: np.ndarray) -> np.ndarray:
    """One frame's (N, 5|6) detections as (N, 6) frame, x, y, w, h, score (det.txt's columns,
    the rest kept out until the stage runs), checked against the det_index its tracks
    `named`."""
    dets = np.asarray(detections, dtype=np.float64)
    if dets.size == 0:
        dets = dets.reshape(0, 6)
    if dets.ndim != 2 or dets.shape[1] not in (5, 6):
        raise ValueError(f"frame {frame}: detections must be (N, 5) or (N, 6), got {dets.shape}")
    if (named >= len(dets)).any():
        raise ValueError(
            f"frame {frame}: a track names detection {int(named.max())} of {len(dets)}: give "
            "the detections that update was given, in their order"
        )
    return np.column_stack([np.full(len(dets), frame), xyxy_to_tlwh(dets[:, :4]), dets[:, 4]])
