"""The counting stage's thresholds: plain data, each validated once (sizes in box sides, the
square root of a box's area)."""

from __future__ import annotations

from collections.abc import Iterable
from dataclasses import dataclass, fields
from functools import partial
from typing import Any

from croptrack.config import Detections, Lifecycle, Refinds
from croptrack.config_files import set_item, set_value, show
from croptrack.errors import ConfigError
from croptrack.names import DEFAULT_MIN_TRACK_LENGTH

__all__ = ["COUNTING", "DEFAULT_COUNTING", "CountingConfig", "counting_config", "split_sets"]

COUNTING = "counting."  # the prefix of a `--set` key that is the counting stage's


@dataclass(frozen=True)
class CountingConfig:
    """Thresholds of the counting stage (sizes in box sides: the square root of a box's area)."""

    max_gap: float = 2.0
    """Seconds a tracklet may be hidden and still be continued by a later one."""
    position_gate: float = 0.6
    """Box sides between where a hidden object is expected and where a tracklet starts."""
    position_growth: float = 0.015
    """Box sides the position gate widens per hidden frame (parallax, own motion)."""
    size_ratio: float = 1.5
    """Largest ratio of the box sides at either side of a gap."""
    unmeasured_gate: float = 0.7
    """Position gates under which the camera's path alone passes a link out of a track end of
    fewer than 3 rows, whatever the neighbours' layout says: the layout judges by the tracks
    that moved as the end did before it (those at its depth), and such an end has no motion to
    choose them by (0: the layout alone judges there too)."""
    measured_cost: float = 1.7
    """The most a link between two tracklets of 3 rows or more may cost: its position and size
    errors squared, in units of their gates, and the time hidden over `max_gap` (3, the most a
    link within the gates costs: no such bound). Their sizes and motion are medians, where the
    gates are as wide as one box's noise needs: a walker gone and another 1.4 times its size
    where it was 49 frames later pass each gate, not all of them at once."""
    rescaled: float = Refinds.size
    """No link across a second or more hidden (`Refinds.after` frames at 30 fps) where the box
    changed scale, both sides the same way, by this much in the sum of the log changes (and
    `Refinds.scale` in the smaller): another object, which the tracker's re-find check split
    (`refinds`); 0: no such test."""
    min_frames: int = DEFAULT_MIN_TRACK_LENGTH
    """Frames from which a track counts on its length (with a mean score >= min_score)."""
    min_score: float = 0.3
    """Mean detector score below which a track never counts."""
    strong_score: float = 0.55
    """Mean score from which a track shorter than min_frames counts (if its motion is steady)."""
    new_score: float = 0.7
    """Mean score from which detections no track holds count as an object (two frames on)."""
    clean_singles: float = 0.3
    """Detections seen in one frame that no track holds, per tracked object, up to which the
    detector is taken to be clean where they are too few (under 10) to judge by their scores:
    then such a detection, alone in its place, is an object."""
    low_singles: float = 0.25
    """Share of those detections (where there are 10 or more) scoring below the 5 % quantile of
    the sure tracks' scores above which the detector is taken to be noisy (its false boxes
    score low), however many there are per tracked object."""
    alone: float = 6.0
    """Box sides (camera-compensated) from every tracked object's rows within `alone_within`,
    for a one-frame detection to be alone in its place."""
    alone_within: float = 0.2
    """Seconds either side of a one-frame detection in which a tracked object's rows may say it
    is that object's box (`alone`, `edge_alone`): a tracked object's stray box lies beside its
    track in time, and over seconds every place has had a neighbour near it (the camera's
    parallax, objects that move on their own)."""
    edge_alone: float = 2.0
    """Box sides, as `alone`, for a one-frame detection that the frame's edge cuts (along the
    way objects cross the view): an object glimpsed as it enters or leaves. A tracked
    object's own such box lies where its track enters or leaves the view (within 1.2 box sides
    on a herd seen from a drone at 7.5 fps), where at `alone` the neighbours coming in beside
    it would hide a glimpsed one."""
    lone_evidence: float = 1.0
    """Nats by which a noisy detector's one-frame detection, alone in its place, must score
    likelier an object's than its lone boxes' (mostly false) to count as an object seen once:
    the scores must say so plainly (at 0 nats, a real detector's false boxes, which score as
    its objects do, counted too)."""
    confirmed: int = Lifecycle.min_hits
    """Tracker rows from which a track is the tracker's object where the detector is noisy
    (judged by its lone boxes): a shorter one (your own loop shows a track from its first match,
    `lifecycle.live_min_hits`) is judged as the detections no track holds, and the detector is
    judged on the longer ones."""
    max_jitter: float = 1.0
    """Box sides per frame a short track's camera-compensated velocity may change."""
    relink_after: int = 3
    """Frames a track went without a box, from which the tracker's link across them (the
    object it found again) is weighed against the other links there (0: never): a track
    re-found after a loss may have taken a neighbour, and the stage sees both sides."""
    look_weight: float = 1.0
    """Where there are frames: how much a link's cost falls per nat by which its end's and
    start's looks are likelier one object's than two neighbours' (`looks.link_evidence`)."""
    look_veto: float = 3.0
    """Nats by which those looks are likelier two objects' from which a link is refused."""
    max_per_frame: int = Detections.max_per_frame
    """Detections a frame the stage reads, the highest-scoring (the tracker's bound)."""

    def __post_init__(self) -> None:
        for f in fields(self):
            value, (low, inclusive, high) = getattr(self, f.name), _RANGES[f.name]
            number = isinstance(value, int | float) and not isinstance(value, bool)
            above = number and (value >= low if inclusive else value > low)
            if not (above and value <= high):  # NaN fails both; a huge int, the second
                bound = f"{'>=' if inclusive else '>'} {low:g} and <= {high:g}"
                raise ConfigError(f"counting.{f.name} must be a number {bound}, got {show(value)}")
        for name in ("min_frames", "max_per_frame", "relink_after", "confirmed"):
            if not isinstance(getattr(self, name), int):
                raise ConfigError(f"counting.{name} must be whole, got {show(getattr(self, name))}")


# Each field's (lowest, whether the lowest is allowed, highest): the values that mean something.
# Every highest is finite (an hour hidden, 100 box sides, as long as the tracker's own bounds), so
# that no number a user writes reaches the arrays as an overflow.
_RANGES = {
    "max_gap": (0.0, False, 3600.0),
    "position_gate": (0.0, False, 100.0),
    "position_growth": (0.0, True, 10.0),
    "size_ratio": (1.0, False, 100.0),
    "unmeasured_gate": (0.0, True, 1.0),
    "measured_cost": (0.0, False, 3.0),
    "rescaled": (0.0, True, 10.0),
    "min_frames": (1, True, 100_000),
    "min_score": (0.0, True, 1.0),
    "strong_score": (0.0, True, 1.0),
    "new_score": (0.0, True, 1.0),
    "clean_singles": (0.0, True, 1000.0),
    "low_singles": (0.0, True, 1.0),
    "alone": (0.0, True, 1000.0),
    "alone_within": (0.0, False, 3600.0),
    "edge_alone": (0.0, True, 1000.0),
    "lone_evidence": (0.0, True, 100.0),
    "confirmed": (1, True, 1000),
    "max_jitter": (0.0, True, 1000.0),
    "relink_after": (0, True, 100_000),
    "look_weight": (0.0, True, 100.0),
    "look_veto": (0.0, False, 1000.0),
    "max_per_frame": (1, True, 10_000),
}


DEFAULT_COUNTING = CountingConfig()  # the stage's thresholds where nobody names any


def split_sets(items: Iterable[str] | None) -> tuple[list[str], list[str]]:
    """(the tracker's, the counting stage's) of `--set` items: those whose KEY starts with
    `counting.` are the stage's."""
    items = list(items or [])
    counting = [s for s in items if s.strip().startswith(COUNTING)]
    return [s for s in items if s not in counting], counting


def counting_config(items: Iterable[str]) -> CountingConfig:
    """The counting stage's thresholds with `--set counting.KEY=VALUE` items over the defaults,
    each value read as YAML (plain data only) and checked alone, so that a one-line ConfigError
    names its item."""
    names = {f.name for f in fields(CountingConfig)}
    values: dict[str, Any] = {}
    for item in items:
        key, text = set_item(item)
        name = key.removeprefix(COUNTING)
        if not key.startswith(COUNTING) or name not in names:
            raise ConfigError(f"--set {show(item)}: unknown counting parameter {key!r}")
        if name in values:  # last-wins would silently drop the first
            raise ConfigError(f"--set {show(item)}: {key} is set twice")
        values[name] = set_value(item, text, partial(_checked, name))
    return CountingConfig(**values)


def _checked(name: str, value: Any) -> Any:
    """`value` if it is one `CountingConfig` can hold as `name`."""
    CountingConfig(**{name: value})
    return value
