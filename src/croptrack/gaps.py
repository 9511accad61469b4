"""Short gaps in a track: a detector's misses, drawn across (a run that writes files) or
coasted over (a live loop), while the video says a gap is a miss.

A detector that drops boxes at random leaves a track without a box for a frame here and there,
while the object stays in view. An object hidden by a leaf or gone from the view leaves gaps
too, and there nothing should be drawn. The two differ in how often: a track seen again one
frame after its last match is 13.6-15.6 % of the track rows at the noise protocol's level A
(which drops a fifth of the boxes) and at most 2.4 % in every truth we have (aiwei_1's
strawberries, the rendered rows at 5 fps; docs/configuration.md). `MissRate` reads that share
from the video so far; above `gaps.min_miss_rate` a short gap is taken for a miss.
"""

from __future__ import annotations

import numpy as np

from croptrack.config import TrackerConfig
from croptrack.tracks import Tracks, TrackState

# The rate is read as if the video began with PRIOR_ROWS rows without a miss: a detector that
# misses 15 % of the rows is seen as such after 100 rows, one that misses 2.4 % never, however
# its first rows fall.
PRIOR_ROWS = 200
LOST = int(TrackState.LOST)


class MissRate:
    """The share of a video's track rows that come one frame after a miss, so far."""

    def __init__(self, min_rate: float) -> None:
        self.min_rate = min_rate
        self.rows = self.single = 0

    def add(self, rows: int, single: int) -> None:
        """`rows` more track rows, `single` of them one frame after their track's last."""
        self.rows += rows
        self.single += single

    @property
    def high(self) -> bool:
        """Whether a short gap is a miss: `min_rate` of the rows (and PRIOR_ROWS) after one."""
        return self.single >= self.min_rate * (self.rows + PRIOR_ROWS)


class GapFill:
    """Rows for the frames a track was missed, at most `max_frames` in a row, on the line
    between its rows either side (score: the lower one's; det_index -1), while the miss rate
    of the rows given so far is high (`MissRate`).

    `fills(frame, rows)` takes each frame's rows in order, (M, 8) as `CropTrack.update` returns
    them (ids in column 4), and gives (gap frame, rows) to add; memory grows with the ids seen
    in the last `max_frames` + 1 frames only. croptrack.backfill adds them to the frames it
    holds.
    """

    def __init__(self, max_frames: int, min_rate: float) -> None:
        if max_frames < 1:
            raise ValueError(f"max_frames must be >= 1, got {max_frames}")
        self.max_frames = max_frames
        self.rate = MissRate(min_rate)
        self._last: dict[int, tuple[int, np.ndarray]] = {}  # id -> (frame, its row) last seen

    def fills(self, frame: int, rows: np.ndarray) -> list[tuple[int, np.ndarray]]:
        """Take `frame`'s rows; the rows of the frames before it that its tracks were missed."""
        last = self._last
        seen = [last.get(int(i), (frame, rows[0])) for i in rows[:, 4]]  # a new id: no gap
        gaps = frame - 1 - np.array([f for f, _ in seen], dtype=np.int64)
        self.rate.add(len(rows), int(np.count_nonzero(gaps == 1)))
        out: list[tuple[int, np.ndarray]] = []
        if self.rate.high:
            for k in np.flatnonzero((gaps >= 1) & (gaps <= self.max_frames)):
                before, after, n = seen[k][1], rows[k], int(gaps[k])
                share = np.arange(1, n + 1)[:, None] / (n + 1)  # each missed frame's part
                filled = np.repeat(after[None], n, axis=0)
                filled[:, :4] = before[:4] + share * (after[:4] - before[:4])
                filled[:, 5], filled[:, 7] = min(before[5], after[5]), -1
                out += [(frame - n + j, filled[j : j + 1]) for j in range(n)]
        for i, row in zip(rows[:, 4].tolist(), rows, strict=True):
            last[int(i)] = (frame, row)
        if len(last) > 4 * len(rows) + 64:  # forget the ids gone too long to be filled
            oldest = frame - self.max_frames - 1
            self._last = {i: v for i, v in last.items() if v[0] >= oldest}
        return out

    def relabel(self, mapping: dict[int, int]) -> None:
        """Ids renamed (old -> new) in the rows given so far (croptrack.crossings)."""
        seen = {old: self._last.pop(old) for old in mapping if old in self._last}
        for old, (frame, row) in seen.items():
            row = row.copy()
            row[4] = mapping[old]
            self._last[mapping[old]] = (frame, row)


class Coasting:
    """A live loop's short gap: a confirmed track missed at most `gaps.live_frames` frames is
    shown at its prediction while the miss rate of the video's matches is high. A run that
    holds results back draws the gap from both sides instead (`GapFill`), and shows none."""

    def __init__(self, config: TrackerConfig) -> None:
        assert config.gaps is not None  # from_config's test
        self.frames = config.gaps.live_frames
        self.min_rate = config.gaps.min_miss_rate
        self.on = self.frames > 0
        self.reset()

    @classmethod
    def from_config(cls, config: TrackerConfig) -> Coasting | None:
        """The policy, or None where the `gaps` section is None (off)."""
        return cls(config) if config.gaps is not None else None

    def hold_back(self, held: bool) -> None:
        """Told whether the loop holds results back (then nothing is coasted)."""
        self.on = not held and self.frames > 0

    def reset(self) -> None:
        """A new video: its miss rate not read yet."""
        self.rate = MissRate(self.min_rate)

    def matched(self, t: Tracks, rows: np.ndarray, frame_id: int) -> None:
        """Count the matches, before they are recorded: those one frame after their last."""
        self.rate.add(len(rows), int(np.count_nonzero(t.last_frame[rows] == frame_id - 2)))

    def shown(self, t: Tracks, frame_id: int) -> np.ndarray | None:
        """The lost tracks to show this frame at their predictions, as a mask; None: none."""
        if not (self.on and self.rate.high):
            return None
        return (t.state == LOST) & t.activated & (frame_id - t.last_frame <= self.frames)
