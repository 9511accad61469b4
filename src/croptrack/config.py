"""TrackerConfig: every parameter of the tracker, validated once, with the paper's defaults.

The frame rate at the top, the rest in one section per part (`detections`, `first`, ...); a
part that is off is a None section. Keys are `SECTION.key` (`--set first.iou_thresh=0.7`); the flat
names of before the sections are still read (files and `--set` note the new name).

Presets live in `croptrack/presets/*.yaml` in BoxMOT's shape: each key has a `default` and,
where it is worth tuning, a `type` and a `range` (or `options`), so one file gives both the
defaults and the search space. A preset may `inherit` another and override some keys.
"""

from __future__ import annotations

import dataclasses
import functools
import logging
import math
import numbers
import types
from collections.abc import Iterable, Mapping
from dataclasses import MISSING, dataclass, field
from importlib import resources
from pathlib import Path
from typing import Annotated, Any, ClassVar, Literal, Union, get_args, get_origin, get_type_hints

import yaml

from croptrack.cmc import camera_motion_names
from croptrack.config_files import (
    decode,
    parse_yaml,
    read_config_text,
    set_item,
    set_value,
    show,
)
from croptrack.errors import ConfigError
from croptrack.files import atomic_write_text
from croptrack.kalman import NSAMode
from croptrack.motion import motion_model_names
from croptrack.names import PRESETS

FirstAssociation = Literal["iou", "greedy", "hungarian"]
AppearanceMetric = Literal["none", "cosine", "reranking"]
OutputBox = Literal["detection", "kalman"]
SecondGate = Literal["none", "mahalanobis"]
LostMotion = Literal["own", "static", "neighbours"]
BirthMotion = Literal["zero", "neighbours"]
OverlapMetric = Literal["iou", "diou"]

log = logging.getLogger("croptrack.config")


@dataclass(frozen=True)
class Range:
    """A field's bounds, written beside it: low <= value <= high (each item of a sequence field:
    low <= item < high, with `length` items)."""

    low: float
    high: float
    length: tuple[int, int] | None = None


# The field types by what they hold; each bound is written once, here or at its field.
Unit = Annotated[float, Range(0.0, 1.0)]  # a share, a score or an IoU distance
Distance2 = Annotated[float, Range(0.0, 2.0)]  # a cosine or DIoU distance
Pixels = Annotated[float, Range(0.0, math.inf)]
Frames = Annotated[int, Range(0, 100_000)]  # a duration in frames at 30 fps
Neighbours = Annotated[int, Range(1, 1000)]  # k of the k-reciprocal re-ranking


@dataclass(frozen=True)
class Section:
    """One part's parameters, named `SECTION.key` (`first.iou_thresh`); each value is checked and
    stored as its annotated type when the section is made (20.0 -> 20 for an int field: a float
    where an int belongs passes range checks and only fails mid-run, as an array index)."""

    name: ClassVar[str]

    def __post_init__(self) -> None:
        for f in dataclasses.fields(self):
            key = f"{self.name}.{f.name}"
            object.__setattr__(self, f.name, _check_value(key, getattr(self, f.name)))


@dataclass(frozen=True)
class Detections(Section):
    """The detection split (Algorithm 1, lines 3-10: D_high above `high_thresh`, D_low between
    the two) and how boxes are compared (the IoU every stage's motion cost is made of)."""

    name = "detections"
    high_thresh: Unit = 0.45  # tau: D_high has score > tau (paper 0.6)
    low_thresh: Unit = 0.1  # ByteTrack's floor: detections at or below it are dropped
    # Bounded work: a frame's boxes beyond this many are dropped, lowest scores first (said
    # once), and so are the unmatched tracks beyond this many, longest unmatched first: every
    # association matrix is then at most (3 x this) x this, whatever the input. Real frames are
    # far under it (the benchmark data: at most 42 boxes a frame).
    max_per_frame: Annotated[int, Range(1, 10_000)] = 1000
    iou_buffer: Annotated[float, Range(0.0, 2.0)] = 0.0  # C-BIoU: every IoU's boxes grown so
    class_aware: bool = False  # only match detections and tracks of the same class

    def __post_init__(self) -> None:
        super().__post_init__()
        if self.low_thresh > self.high_thresh:
            raise ConfigError(
                f"detections.low_thresh ({self.low_thresh}) must not exceed "
                f"detections.high_thresh ({self.high_thresh})"
            )


@dataclass(frozen=True)
class First(Section):
    """The first association (Algorithm 1, line 14; stages.FirstAssociation): ByteTrack's IoU
    matching ('iou'), or the paper's one-to-many candidates with greedy ('greedy', paper) or
    Hungarian resolution of the fused appearance cost. On look-alike crops appearance there only
    adds swaps; it re-identifies lost tracks instead."""

    name = "first"
    association: FirstAssociation = "iou"  # paper: greedy
    iou_thresh: Unit = 0.8  # candidates have IoU distance below this (IoU > 0.2)
    fuse_score: bool = False  # ByteTrack multiplies IoU similarity by the score
    delta: Pixels = 600.0  # spatial gate (px) of the greedy or Hungarian candidates
    unconfirmed_first: bool = True  # unconfirmed tracks join this association (paper: no)
    # There, an unconfirmed track's IoU distance counts this much more: the short track of a
    # jittered or false box beside an object takes the object's box only when it overlaps it
    # clearly better than the object's own track (paper: no such competition, so 0).
    unconfirmed_margin: Unit = 0.1
    # There, too, a track matched in the last frame gains this much more from a box than a lost
    # one (each keeps its own gate): where both overlap one box, the lost track's coasted
    # prediction takes it only if it overlaps clearly better (paper: no such rule, so 0).
    lost_margin: Unit = 0.1
    # The margin grows by itself every this many frames the track has been lost (its coasted
    # prediction drifts further from its object each frame); 0 keeps it fixed.
    lost_margin_frames: Annotated[int, Range(0, 100_000)] = 30


@dataclass(frozen=True)
class Appearance(Section):
    """Which distance the appearance steps use ('none' = motion only, ByteTrack), its fusion with
    the motion cost, the k-reciprocal re-ranking and the EMA prototype bank (eq. 7)."""

    name = "appearance"
    metric: AppearanceMetric = "cosine"  # paper: reranking (as good, 2.5x slower)
    weight: Unit = 0.75  # lambda in C = lambda C_a + (1 - lambda) C_m
    gate: Distance2 = 0.5  # cosine distance above which appearance is ignored
    k1: Neighbours = 20
    k2: Neighbours = 6
    lambda_r: Unit = 0.3
    # Prototype momenta in [0, 1) (a momentum of 1 never learns).
    alphas: Annotated[tuple[float, ...], Range(0.0, 1.0, length=(1, 16))] = (0.1, 0.5, 0.9)
    distinct_prototypes: bool = True  # a new track's bank holds one prototype, not P copies
    renormalise_prototypes: bool = True
    update_bank_on_low: bool = False


@dataclass(frozen=True)
class Second(Section):
    """The second association (stages.AppearanceReid): lost tracks re-identified by the fused
    cost, Hungarian; only with an appearance metric."""

    name = "second"
    thresh: Distance2 = 0.8
    gate: SecondGate = "mahalanobis"  # also gate pairs by the Kalman prediction
    fuse_score: bool = False
    delta: Pixels = 600.0  # spatial gate (px)


@dataclass(frozen=True)
class Low(Section):
    """The third association (ByteTrack's low-score step, stages.LowScore), IoU distance."""

    name = "low"
    thresh: Unit = 0.9  # paper 0.5
    on_lost: bool = False  # low-score detections may also revive lost tracks


@dataclass(frozen=True)
class Unconfirmed(Section):
    """New tracks not yet confirmed: their own IoU pass (stages.UnconfirmedPass, when they do not
    join the first association) and how long a missed one waits (lifecycle)."""

    name = "unconfirmed"
    thresh: Unit = 0.9  # IoU distance (paper 0.7)
    buffer: Frames = 2  # a missed new track waits this long (paper 0: removed)


@dataclass(frozen=True)
class Loose(Section):
    """Loose pass (stages.LoosePass; not in the paper, which has none: `loose: null`): tracks
    left after the low-score step take the high detections left, IoU distance below `thresh`
    (IoU > 0.1): a low frame rate's overlaps, after a better-overlapping low-score box could
    claim its track."""

    name = "loose"
    thresh: Annotated[float, Range(1e-9, 1.0)] = 0.9
    lost_margin: Unit = 0.1  # as first.lost_margin: a lost track gives way to one seen last frame
    lost_margin_frames: Annotated[int, Range(0, 100_000)] = 30  # as first.lost_margin_frames


@dataclass(frozen=True)
class MotionReid(Section):
    """Re-identification by motion alone (stages.MotionReid; not in the paper: `motion_reid:
    null`): where no appearance feature comes with a frame's boxes (no embedder, no frames), a
    lost track takes the high box left nearest its predicted centre, within `gate` box sides
    plus `growth` a frame it has been lost, at sides within `size_ratio`, if it was moving at
    least `min_speed` box sides a frame on its own (the filter's velocity, the camera's motion
    taken out) or `image_speed` in the image (that plus the camera's motion this frame) once
    `carried_min_lost` frames from its last match (a still fruit missed in one frame stays
    under its prediction, where the IoU steps take it: a box beyond any IoU is another's). A fruit
    hidden 5-30 frames reappears 1-2 box sides from where the Kalman filter coasted it: no IoU
    is left, and without features the appearance step cannot look. People or animals under a
    still or slowly panning camera move slower than that, and one who vanished is mostly gone.
    The fruit stand still in the field, so a robot's camera alone moves them in the image."""

    name = "motion_reid"
    gate: Annotated[float, Range(1e-9, 10.0)] = 1.0  # box sides (sqrt of the track's area)
    growth: Annotated[float, Range(0.0, 1.0)] = 0.05  # box sides per frame lost
    size_ratio: Annotated[float, Range(1.0, 10.0)] = 1.5  # largest ratio of the box sides
    min_speed: Annotated[float, Range(0.0, 10.0)] = 0.1  # box sides a frame, own motion
    image_speed: Annotated[float, Range(0.0, 10.0)] = 0.2  # box sides a frame, camera included
    carried_min_lost: Annotated[int, Range(1, 1000)] = 3  # frames, for a track only carried


@dataclass(frozen=True)
class Leftover(Section):
    """PineSORT's leftover stage (stages.Leftover): detections left by every step, high and low,
    against the tracks left, by DIoU distance (1 - IoU plus the centre distance's share of the
    enclosing box's); pairs match below `thresh`."""

    name = "leftover"
    thresh: Annotated[float, Range(1e-9, 2.0)] = 0.9


@dataclass(frozen=True)
class Lifecycle(Section):
    """Births, confirmation, the miss grace, removal and merging (lifecycle.Lifecycle)."""

    name = "lifecycle"
    new_track_thresh: Unit = 0.45  # unmatched D_high at or above this start tracks (paper 0.6)
    # ByteTrack: a track is shown from its second match, dies unconfirmed on a miss. An id is
    # shown from its `min_hits`-th match (birth included; paper, ByteTrack: 2), and runs that
    # write files (or video) then show it from its birth (croptrack.backfill; paper: no), each
    # frame held back `confirm_window` frames. Together: every track that reaches 3 matches,
    # whole; the tracks of false boxes and of a jittered box's echo, never.
    min_hits: Annotated[int, Range(1, 1000)] = 3
    backfill: bool = True
    # A live loop cannot wait for the backfill (`CropTrack.update` alone, `track_stream(...,
    # hold_back=False)`): with `backfill` on it confirms an id at this match instead (1: shown
    # from its birth, which at 5-10 fps is much of a short track), and one match later for
    # each share in `live_short_births` that the births seen so far (past 20) exceed in dying
    # before their second match (a noisy detector's false boxes), never later than
    # `min_hits` (docs/configuration.md).
    live_min_hits: Annotated[int, Range(1, 1000)] = 1
    live_short_births: Annotated[tuple[float, ...], Range(0.0, 1.0, length=(1, 8))] = (0.25, 0.4)
    track_buffer: Annotated[int, Range(1, 100_000)] = 60  # frames at 30 fps (2 s; paper 30)
    miss_grace: Frames = 0  # an unmatched track stays tracked this long before it is lost
    # A lost track found again counts its time lost from its match before the loss until this
    # many more matches (0: from the new match, ByteTrack's). A track whose object is gone
    # (a walker who vanished) otherwise lives on by taking a box in passing every second or
    # so, each one restarting its `track_buffer`, and takes it from the track it belongs to
    # (docs/configuration.md).
    revival_hits: Annotated[int, Range(0, 1000)] = 1
    # No new track overlapping an alive one more than this (IoU, or DIoU under the metric); None
    # (or 1, which no overlap exceeds): no such rule.
    birth_overlap: Annotated[float | None, Range(0.0, 1.0)] = None
    birth_overlap_metric: OverlapMetric = "iou"
    duplicate_iou: Unit = 0.15  # tracked/lost pairs closer than this IoU distance are merged

    def __post_init__(self) -> None:
        super().__post_init__()
        if self.birth_overlap == 1.0:
            object.__setattr__(self, "birth_overlap", None)


@dataclass(frozen=True)
class Gaps(Section):
    """Gap filling (backfill.GapFill; not in the paper: `gaps: null`): a run that holds results
    back draws a track across the frames it was missed, at most `max_frames`, on the line
    between its rows either side, while the video's detector misses boxes one frame at a time:
    one-frame gaps at least `min_miss_rate` of the track rows so far. A detector that drops
    boxes at random leaves many (13.6-15.6 % of the rows at the noise protocol's level A, which
    drops a fifth), and there the object was in view; an object hidden or out of the truth
    leaves few (at most 2.4 % of the rows in every truth we have: aiwei_1's, the rendered
    rows' at 5 fps), and a gap there is no object (croptrack.gaps)."""

    name = "gaps"
    max_frames: Annotated[int, Range(1, 100)] = 3  # detector misses, not time: not rate-scaled
    min_miss_rate: Unit = 0.05
    # A live loop shows a confirmed track missed this many frames at its prediction instead
    # (0: never), while the miss rate is as high; it cannot know the track comes back.
    live_frames: Annotated[int, Range(0, 100)] = 1


@dataclass(frozen=True)
class Smoothing(Section):
    """Fixed-lag smoothing (smoothing.Smoother; not in the paper: `smoothing: null`): a run that
    holds results back writes each box of a track's consecutive matches as the Kalman filter
    would have placed it knowing up to `lag` frames more (Rauch-Tung-Striebel), so a jittered
    box is drawn where its neighbours in time put it and a clean one, which the filter trusts,
    stays. Read with `motion.model: velocity` and `motion.output_box: kalman`."""

    name = "smoothing"
    lag: Annotated[int, Range(1, 100)] = 3  # frames, not time: the filter's steps


@dataclass(frozen=True)
class Crossings(Section):
    """Crossing repair (not in the paper: `crossings: null`): a run that holds results back
    gives two tracks whose boxes overlapped (IoU above `overlap`) their ids back where each
    one's motion before (a line through `before` frames at 30 fps of its centres and heights)
    and size continue in the other's rows after, at a cost under `threshold` of reading them as
    their own (crossings.CrossingRepair); your own loop exchanges two such tracks' boxes at the
    match, each read by its line through `live_before` frames (crossings.CrossingCheck)."""

    name = "crossings"
    threshold: Unit = 0.45
    overlap: Unit = 0.3
    before: Annotated[int, Range(3, 3000)] = 12  # frames at 30 fps (at least 3 at any rate)
    # frames of the video, not scaled: one box after needs a line through more rows before
    live_before: Annotated[int, Range(3, 3000)] = 12


@dataclass(frozen=True)
class Refinds(Section):
    """Re-find check (not in the paper: `refinds: null`): a track found again after at least
    `after` frames at 30 fps lost on a box of another scale (both sides changed the same way, by
    at least `size` in the sum of their log changes and `scale` in the smaller) gets a new id
    from there: in a run that holds results back on the rows held after (crossings.RefindSplit),
    in your own loop at the match (crossings.RefindCheck)."""

    name = "refinds"
    size: Annotated[float, Range(0.0, 10.0)] = 0.5
    scale: Annotated[float, Range(0.0, 10.0)] = 0.15
    after: Annotated[int, Range(1, 100_000)] = 30  # frames at 30 fps


@dataclass(frozen=True)
class Occlusion(Section):
    """Occlusion-aware restoration (FastTracker; occlusion.OcclusionPolicy): an unmatched track
    whose predicted box is covered by a matched track's box stays tracked longer, its velocity
    rolled back and damped and its box enlarged, so that it is found again where it went behind
    its neighbour."""

    name = "occlusion"
    cover: Annotated[float, Range(0.0, 1.0 - 1e-9)] = 0.7  # share of its area covered (1: off)
    frames: Frames = 10  # an occluded track stays tracked this long
    window: Frames = 40  # a lost track occluded this recently is kept
    rollback: Annotated[int, Range(0, 30)] = 5  # velocity of this many updates ago
    damping: Unit = 0.89  # then multiplied by this
    enlarge: Annotated[float, Range(1.0, 4.0)] = 1.1  # box height (aspect kept) x this


@dataclass(frozen=True)
class Motion(Section):
    """The motion model (croptrack.motion): velocity (the paper's), position (AgriSORT), flow
    (NTrack) or a plug-in's, the camera-motion estimator (croptrack.cmc) that moves its
    predictions with the camera, the constant-velocity filter's noise and the box written."""

    name = "motion"
    model: str = "velocity"
    camera: str = "auto"  # estimator (croptrack.cmc): frames, else boxes (paper: none)
    # The written box: the motion model's filtered one smooths a noisy detector's jitter (under
    # NSA a confident box moves it most). Paper: the matched detection's box.
    output_box: OutputBox = "kalman"
    nsa: NSAMode = "paper"
    # The aspect ratio's process noise (std a frame). ByteTrack's 0.01 suits a walking person;
    # a crop's box changes shape as the camera turns, climbs or passes it (and as leaves cover
    # it), and with 0.01 the filtered box lags behind: rendered grapes/drone 30 fps LocA of the
    # filtered boxes 89.4 (0.01) -> 91.5 (0.1); see output_box.
    aspect_noise: Annotated[float, Range(0.0, 1.0)] = 0.1  # paper (ByteTrack's filter): 0.01
    # Process noise adapted to the video (kalman.NoiseScale): its scale's log moves this much a
    # frame per unit of correlation between a track's consecutive innovations. Paper: 0 (fixed).
    # The scale may fall to smooth a jittery detector, but not rise above ByteTrack's noise:
    # following lagging boxes faster cost identities at 10-15 fps (docs/results.md).
    noise_adaptation: Unit = 0.1
    noise_scale_min: Annotated[float, Range(0.01, 1.0)] = 0.5
    noise_scale_max: Annotated[float, Range(1.0, 100.0)] = 1.0
    # The written box's own filter (output_box kalman, the noise adapted): its scale may fall
    # to this instead. A filter that follows a turning object keeps the identities; one that
    # trusts each jittered box less places it better (docs/configuration.md). Paper: one filter.
    output_noise_min: Annotated[float, Range(0.01, 1.0)] = 0.25
    lost_motion: LostMotion = "own"  # a lost track moves by: own velocity, none, its neighbours'
    # A new track's velocity: zero (ByteTrack; the paper), or its measured neighbours' median
    # (where the camera's motion is in the tracks' velocities, a new fruit moves as they do).
    birth_motion: BirthMotion = "neighbours"


@dataclass(frozen=True, init=False)
class TrackerConfig:
    """All tracker parameters: the frame rate at the top, each part's own in its section
    (`detections`, `first`, `appearance`, ...; None: the part is off). The defaults are the
    best configuration measured on field-like video (moving camera, 5-30 fps, noisy detections;
    docs/results.md): the paper's CropTrack (the `croptrack` preset, Algorithm 1) with
    camera-motion compensation, looser gates and process noise adapted to the video.
    Each departure from the paper is marked where it is set. Every default is written here
    once; a preset file (`croptrack/presets/`) holds only its differences and search ranges.

    Made from keywords: `frame_rate`, sections (a Section, a mapping or None), `SECTION.key`
    (`**{"first.iou_thresh": 0.7}`) or the flat names of before the sections
    (`first_iou_thresh=0.7`, `track_buffer=60`, read silently here; files and `--set` note the
    new name). A flat name still reads (`cfg.track_buffer`) for users' code; the parts read
    sections."""

    frame_rate: Annotated[float, Range(1e-3, 10_000.0)] = 30.0
    # The parts' sections.
    detections: Detections = field(default_factory=Detections)
    first: First = field(default_factory=First)
    appearance: Appearance = field(default_factory=Appearance)
    second: Second = field(default_factory=Second)
    low: Low = field(default_factory=Low)
    unconfirmed: Unconfirmed = field(default_factory=Unconfirmed)
    loose: Loose | None = field(default_factory=Loose)
    motion_reid: MotionReid | None = field(default_factory=MotionReid)
    leftover: Leftover | None = None
    lifecycle: Lifecycle = field(default_factory=Lifecycle)
    gaps: Gaps | None = field(default_factory=Gaps)
    smoothing: Smoothing | None = field(default_factory=Smoothing)
    crossings: Crossings | None = field(default_factory=Crossings)
    refinds: Refinds | None = field(default_factory=Refinds)
    occlusion: Occlusion | None = None
    motion: Motion = field(default_factory=Motion)

    def __init__(self, **values: Any) -> None:
        for name, value in _resolve(None, values).items():
            object.__setattr__(self, name, value)
        if self.motion.model == "flow" and self.motion.camera != "none":
            raise ConfigError(
                "motion.camera must be none with the dense flow (motion.model flow), which "
                f"already moves tracks with the camera (got {self.motion.camera!r})"
            )

    def __getattr__(self, name: str) -> Any:
        """A flat name of before the sections (`cfg.first_iou_thresh`), for users' code: the
        section's value, or the off value of a section that is None (`leftover_thresh` 0)."""
        if name not in _FLAT:
            raise AttributeError(f"{type(self).__name__!r} object has no attribute {name!r}")
        value = self.value(_FLAT[name])
        return _OFF.get(_FLAT[name]) if value is None else value

    def value(self, key: str) -> Any:
        """The value of a top-level field or `SECTION.key` (an off section's: its off value)."""
        section, _, sub = key.partition(".")
        if not sub:
            return getattr(self, section)
        part = getattr(self, section)
        if part is None:
            return _OFF.get(key, _FIELD_DEFAULTS[key])
        return getattr(part, sub)

    @property
    def max_time_lost(self) -> int:
        """Frames a lost track is kept: the track buffer scaled to the sequence frame rate."""
        return max(1, self.frames(self.lifecycle.track_buffer))

    @property
    def unconfirmed_wait(self) -> int:
        """Frames a missed new track waits as lost: the unconfirmed buffer scaled to the
        sequence frame rate, at least one; 0 without the buffer (removed at its first miss)."""
        buffer = self.unconfirmed.buffer
        return max(1, self.frames(buffer)) if buffer else 0

    @property
    def confirm_window(self) -> int:
        """Frames from a new track's first match to its confirmation, at most: `min_hits` - 1
        more matches, each at most `unconfirmed_wait` missed frames after the last (the next
        frame without the buffer). How long `backfill` holds a frame back."""
        return (self.lifecycle.min_hits - 1) * (self.unconfirmed_wait + 1)

    def frames(self, at_30fps: int) -> int:
        """A duration given in frames at 30 fps, in frames of this sequence's frame rate."""
        return int(round(self.frame_rate / 30.0 * at_30fps))

    def replace(self, **changes: Any) -> TrackerConfig:
        """A copy with some values changed (validated again); keys as `TrackerConfig(...)`."""
        return TrackerConfig(**_resolve(self, changes))

    def unread(self, keys: Iterable[str]) -> list[str]:
        """For each of `keys` (`SECTION.key` or top-level) that the chosen parts never read: why,
        naming the part that would read it."""
        return [f"{key}: {why}" for key in keys if (why := _unread_reason(self, key))]

    def to_dict(self) -> dict[str, Any]:
        """Plain data (YAML/JSON-ready): top-level values, then each section (or None)."""
        out = {}
        for f in dataclasses.fields(self):
            value = getattr(self, f.name)
            out[f.name] = dataclasses.asdict(value) if isinstance(value, Section) else value
            if isinstance(out[f.name], dict):  # lists, as YAML and JSON write them
                out[f.name] = {k: _plain(v) for k, v in out[f.name].items()}
        return out

    def to_yaml(self, path: str | Path) -> None:
        """Write the configuration as a YAML file of its sections, atomically."""
        atomic_write_text(path, yaml.safe_dump(self.to_dict(), sort_keys=False))

    @classmethod
    def preset(cls, name: str) -> TrackerConfig:
        """One of PRESETS: the ablation ladder, its variants and the public code's departures."""
        spec = preset_spec(name)  # each default is checked there, at its line
        try:
            return cls(**{k: v["default"] for k, v in spec.items() if "default" in v})
        except ConfigError as exc:  # defaults that conflict (detections.low_thresh > high)
            raise ConfigError(f"{_preset_source(name)}: {exc}") from None

    @classmethod
    def from_dict(
        cls,
        values: Mapping[str, Any],
        *,
        source: str = "configuration",
        lines: Mapping[str, int] | None = None,
    ) -> TrackerConfig:
        """Build from plain data; `preset: NAME` picks the base, unknown keys are rejected.

        Sections are mappings (`first: {iou_thresh: 0.7}`) or null; a flat key of before the
        sections is read with a note of its new name. `lines` (`SECTION.key` -> line of
        `source`) lets a value's error point at its line.
        """
        values = dict(values)
        base = values.pop("preset", "default")
        plain = {}
        lines = dict(lines or {})
        for key, value in _flatten(values, source, lines).items():
            if key in _SECTIONS:  # a null section
                plain[key] = None
                continue
            where = f"{source}:{lines[key]}" if lines and key in lines else source
            try:
                plain[key] = _check_value(key, _spec_default(key, value))
            except ConfigError as exc:
                raise ConfigError(f"{where}: {exc}") from None
        try:
            config = cls.preset(base).replace(**plain)
        except ConfigError as exc:
            raise ConfigError(f"{source}: {exc}") from None
        for problem in config.unread(plain):
            log.warning("%s: %s", source, problem)
        return config

    @classmethod
    def from_yaml(cls, path: str | Path) -> TrackerConfig:
        """Load a user's YAML file (plain `key: value`, or BoxMOT's `key: {default: ...}`)."""
        path = Path(path)
        data, lines = parse_yaml(read_config_text(path), str(path))
        if data is None:
            data = {}
        if not isinstance(data, dict):
            raise ConfigError(f"{path}: expected a mapping of parameter names to values")
        return cls.from_dict(data, source=str(path), lines=lines)

    @classmethod
    def load(cls, preset_or_path: str | Path) -> TrackerConfig:
        """A preset name or a YAML file path (what the CLI's --config takes)."""
        if str(preset_or_path) in PRESETS:
            return cls.preset(str(preset_or_path))
        path = Path(preset_or_path)
        if path.suffix in (".yaml", ".yml") or path.exists():
            if not path.is_file():
                raise ConfigError(f"{path}: no such configuration file")
            return cls.from_yaml(path)
        raise ConfigError(
            f"unknown preset {str(preset_or_path)!r}; choose one of {', '.join(PRESETS)} "
            "or give a .yaml file"
        )


def config_key(name: str) -> str:
    """`SECTION.key` for a flat name of before the sections (`first_iou_thresh`), else `name`."""
    return _FLAT.get(name, name)


def _resolve(base: TrackerConfig | None, changes: Mapping[str, Any]) -> dict[str, Any]:
    """Every field's value: `base`'s (or the default) with `changes` (keys as TrackerConfig's)
    applied; a section whose switch is at its off value (`occlusion.cover` 1) becomes None."""
    top, whole, items = {}, {}, {}
    for key, value in _flow_as_model(changes).items():
        name = _FLAT.get(key, key)
        if name in _SECTIONS:
            whole[name] = value
        elif name in _TYPES:
            section, _, sub = name.partition(".")
            if sub:
                items.setdefault(section, {})[sub] = value
            else:
                top[name] = _check_value(name, value)
        else:
            raise ConfigError(f"unknown tracker parameter(s): {show(key)}")
    out = {}
    for f in dataclasses.fields(TrackerConfig):
        current = getattr(base, f.name) if base is not None else _default(f)
        if f.name not in _SECTIONS:
            out[f.name] = top.get(f.name, current)
        else:
            current = whole.get(f.name, current)
            out[f.name] = _section(f.name, current, items.get(f.name, {}))
    return out


def _flow_as_model(changes: Mapping[str, Any]) -> Mapping[str, Any]:
    """`track_flow: true` as `motion.model: flow`. The key is removed: the dense flow over the
    velocity model is the motion model `flow`, and NTrack, its one user, runs on that."""
    if "track_flow" not in changes:
        return changes
    changes = dict(changes)
    if _check_value("track_flow", changes.pop("track_flow")):
        model = changes.pop("motion_model", changes.get("motion.model", "flow"))
        if model != "flow":
            raise ConfigError(f"track_flow is motion.model flow now, not over {show(model)}")
        changes["motion.model"] = "flow"
    return changes


def _default(f: dataclasses.Field) -> Any:
    """A field's default (a section's: made afresh, after this module's checks exist)."""
    return f.default_factory() if f.default is MISSING else f.default


def _section(name: str, current: Any, changes: dict[str, Any]) -> Section | None:
    """Section `name` from `current` (a Section, a mapping or None) with `changes` applied; None
    where its switch is at the off value."""
    kind = _SECTIONS[name]
    if isinstance(current, kind) and not changes:
        return current
    if isinstance(current, kind):
        values = dataclasses.asdict(current)
    elif isinstance(current, Mapping):
        values = dict(current)
        unknown = set(values) - {f.name for f in dataclasses.fields(kind)}
        if unknown:
            keys = ", ".join(f"{name}.{k}" for k in sorted(map(str, unknown)))
            raise ConfigError(f"unknown tracker parameter(s): {keys}")
    elif current is None and name in _SWITCHES:
        if _SWITCHES[name] not in changes:
            return None  # a key of an off section changed, the section left off (unread says)
        values = {}
    else:
        raise ConfigError(f"{name} must be a mapping of its keys, got {show(current)}")
    values.update(changes)
    if name in _SWITCHES:
        switch = values.get(_SWITCHES[name])
        if not isinstance(switch, bool) and switch == _OFF[f"{name}.{_SWITCHES[name]}"]:
            return None
    return kind(**values)


def _smoothing_unread(config: TrackerConfig) -> str | None:
    """Why the smoother (a constant-velocity filter's, on its own boxes) cannot run, or None."""
    if config.motion.model != "velocity" or config.motion.output_box != "kalman":
        return "never read: smoothing needs motion.model velocity and motion.output_box kalman"
    return None


def _unread_reason(config: TrackerConfig, key: str) -> str | None:
    """Why the chosen parts never read `key`, naming the part that would; None if read."""
    section, _, sub = _FLAT.get(key, key).partition(".")
    if section in _SWITCHES and getattr(config, section) is None and sub:
        switch = f"{section}.{_SWITCHES[section]}"
        return f"never read: the {section} stage is off (set {switch} to turn it on)"
    metric = config.appearance.metric
    if section == "second" and metric == "none":
        return "never read: the second association (stages.AppearanceReid) needs appearance.metric"
    if section == "appearance" and sub != "metric" and sub and metric == "none":
        return "never read: appearance.metric is none (motion only)"
    if section == "appearance" and sub in ("k1", "k2", "lambda_r") and metric != "reranking":
        return "never read: re-ranking (appearance_cost) reads it under appearance.metric reranking"
    if key in ("first.delta", "delta_first") and config.first.association == "iou":
        return "never read: the first association reads it under first.association greedy/hungarian"
    if section == "unconfirmed" and sub == "thresh" and config.first.unconfirmed_first:
        return "never read: stages.UnconfirmedPass runs only with first.unconfirmed_first false"
    if key in ("lifecycle.live_min_hits", "lifecycle.live_short_births") and not (
        config.lifecycle.backfill
    ):
        return "never read: lifecycle.min_hits holds in every loop without lifecycle.backfill"
    if section == "smoothing" and sub and config.smoothing is not None:
        return _smoothing_unread(config)
    if section == "motion":
        return _motion_unread(config, _FLAT.get(key, key))
    return None


def _motion_unread(config: TrackerConfig, key: str) -> str | None:
    """Why the motion model never reads `key` (a `motion.` one), or None."""
    motion = config.motion
    if key == "motion.lost_motion" and motion.model == "position":
        return "never read: motion.model position keeps a lost track where it was last seen"
    if key != "motion.output_noise_min":
        return None
    if motion.output_box != "kalman" or motion.model not in ("velocity", "position"):
        return (
            "never read: the written box has a filter of its own only with motion.output_box "
            "kalman and motion.model velocity or position"
        )
    if motion.noise_adaptation == 0:
        return "never read: without motion.noise_adaptation both filters keep ByteTrack's noise"
    return None


def parse_overrides(items: Iterable[str]) -> dict[str, Any]:
    """`KEY=VALUE` strings (a CLI's `--set`) as plain data, checked against TrackerConfig; KEY is
    `SECTION.key` or top-level (a flat name of before the sections: noted with its new name).

    Values are read as YAML (`0.5`, `true`, `[0.2, 0.8]`) except for choice fields, whose words
    (`none`, `off`) YAML would turn into null or false.
    """
    out: dict[str, Any] = {}
    for item in items:
        key, text = set_item(item)
        if key in _FLAT or key == "track_flow":
            log.warning("--set %s: now named %s", key, _FLAT.get(key, "motion.model (flow)"))
            key = _FLAT.get(key, key)
        if key not in _TYPES:
            raise ConfigError(f"--set {show(item)}: unknown tracker parameter {key!r}")
        if key in out:  # last-wins would silently drop the first
            raise ConfigError(f"--set {show(item)}: {key} is set twice")
        literal = get_origin(_TYPES[key]) is Literal or _TYPES[key] is str
        value = set_value(item, text, functools.partial(_check_value, key), literal=literal)
        out[key] = _plain(value)  # plain data, as YAML gives
    config = TrackerConfig().replace(**out)  # validate once, before any work
    for problem in config.unread(out):
        log.warning("--set %s", problem)
    return out


def _flatten(values: Mapping[str, Any], source: str, lines: dict[str, int]) -> dict[str, Any]:
    """A configuration's mapping as `SECTION.key` -> value (a null section: `SECTION` -> None);
    a flat key of before the sections is mapped, with a note of its new name (and its line in
    `lines`)."""
    out: dict[str, Any] = {}
    for key, value in values.items():
        where = f"{source}:{lines[key]}" if key in lines else source
        if key in _SECTIONS and (value is None or isinstance(value, dict)):
            out.update(_section_items(key, value, where))
            continue
        if key == "track_flow":
            log.warning("%s: track_flow is now motion.model: flow", where)
        if key in _FLAT:
            log.warning("%s: %s is now named %s", where, key, _FLAT[key])
            if key in lines:
                lines.setdefault(_FLAT[key], lines[key])
            key = _FLAT[key]
        elif key not in _TYPES:
            raise ConfigError(f"{where}: unknown tracker parameter {show(key)}")
        if key in out:
            raise ConfigError(f"{where}: {key} is given twice")
        out[key] = value
    return out


def _section_items(section: str, value: dict | None, where: str) -> dict[str, Any]:
    """A section's mapping as `SECTION.key` -> value; a null section as `SECTION` -> None."""
    if value is None:
        return {section: None}
    unknown = [f"{section}.{k}" for k in value if f"{section}.{k}" not in _TYPES]
    if unknown:
        raise ConfigError(f"{where}: unknown tracker parameter {show(unknown[0])}")
    return {f"{section}.{k}": item for k, item in value.items()}


def preset_spec(name: str) -> dict[str, dict[str, Any]]:
    """The preset's keys (`SECTION.key`) as BoxMOT-style specs `{default, type?, range?/options?}`,
    inherited; a key the files give no default takes TrackerConfig's."""
    spec = _preset_spec(name, ())
    for key, entry in spec.items():
        if "default" not in entry:
            value = _FIELD_DEFAULTS[key]
            entry["default"] = _plain(value)
    return spec


def _preset_source(name: str) -> str:
    return f"croptrack/presets/{name}.yaml"


def _preset_spec(name: Any, chain: tuple[str, ...]) -> dict[str, dict[str, Any]]:
    """`preset_spec(name)`, reached from the presets in `chain` by `inherit` (a cycle would
    recurse until Python's limit)."""
    if not isinstance(name, str) or name not in PRESETS:
        via = f"{_preset_source(chain[-1])}: inherit: " if chain else ""
        raise ConfigError(f"{via}unknown preset {show(name)}; choose one of {', '.join(PRESETS)}")
    source = _preset_source(name)
    if name in chain:  # named by the file whose `inherit` closes the cycle
        cycle = " -> ".join((*chain, name))
        raise ConfigError(f"{_preset_source(chain[-1])}: inherit cycle {cycle}")
    raw_bytes = resources.files("croptrack.presets").joinpath(f"{name}.yaml").read_bytes()
    raw, lines = parse_yaml(decode(raw_bytes, source), source)
    raw = raw if raw is not None else {}
    if not isinstance(raw, dict):
        raise ConfigError(f"{source}: expected a mapping of parameter names to specs")
    parent = raw.pop("inherit", None)
    spec = _preset_spec(parent, (*chain, name)) if parent is not None else {}
    for key, value in _flatten(raw, source, lines).items():
        where = f"{source}:{lines[key]}" if key in lines else source  # merged (<<) keys: none
        if key in _SECTIONS:  # `SECTION: null`: off, whatever the parent set in it
            spec = {k: v for k, v in spec.items() if not k.startswith(f"{key}.")}
            spec[key] = {"default": None}
            continue
        entry = value if isinstance(value, dict) else {"default": value}
        if not set(entry) <= _SPEC_KEYS:
            extra = ", ".join(sorted(set(entry) - _SPEC_KEYS))
            raise ConfigError(f"{where}: {key}: unknown spec key(s) {extra}")
        if "default" in entry:
            try:
                _check_value(key, entry["default"])
            except ConfigError as exc:
                raise ConfigError(f"{where}: {exc}") from None
        spec[key] = {**spec.get(key, {}), **entry}
    return spec


def search_space(name: str) -> dict[str, dict[str, Any]]:
    """The tunable keys of a preset (those with a `range` or `options`), less those its parts
    never read whatever the space's choices pick (`second.*` under `appearance.metric: none`,
    the agrisort preset inheriting the croptrack preset's ranges): a trial that varies a value
    nothing reads is a trial wasted."""
    space = {k: v for k, v in preset_spec(name).items() if "range" in v or "options" in v}
    base = TrackerConfig.preset(name)
    variants = [base] + [
        base.replace(**{key: option})
        for key, spec in space.items()
        for option in spec.get("options", ())
    ]
    return {k: v for k, v in space.items() if any(not c.unread([k]) for c in variants)}


def _check_value(name: str, value: Any) -> Any:
    """`value` for field `name` as its annotated type, within bounds; ConfigError naming it.

    Strict on purpose: YAML and `--set` give `20.0`, `'0'` or `{0.2: a}` as readily as the
    intended value, and a wrong type passes a range check only to fail mid-run.
    """
    if name in _OFF and value == _OFF[name] and not isinstance(value, bool):
        return value  # a section's switch at its off value: the section is None
    kind = _TYPES[name]
    if get_origin(kind) is tuple:
        return _check_items(name, get_args(kind)[0], value)
    value = _as_type(name, kind, value)
    if isinstance(value, int | float) and not isinstance(value, bool):
        bound = _BOUNDS.get(name)
        lo, hi = (bound.low, bound.high) if bound is not None else (-math.inf, math.inf)
        if not lo <= value <= hi:
            raise ConfigError(f"{name} must be in [{lo}, {hi}], got {show(value)}")
    return value


def _plain(value: Any) -> Any:
    """A field's value as plain data: a tuple as a list."""
    return list(value) if isinstance(value, tuple) else value


def _check_items(name: str, kind: Any, value: Any) -> tuple[Any, ...]:
    """A `tuple[kind, ...]` field: a list or tuple (not a string or mapping) of `kind`."""
    if not isinstance(value, list | tuple):
        raise ConfigError(f"{name} must be a list of numbers, got {show(value)}")
    bound = _BOUNDS.get(name, Range(-math.inf, math.inf))
    lo, hi = bound.length or (0, 1000)
    if not lo <= len(value) <= hi:
        raise ConfigError(f"{name} must hold {lo} to {hi} values, got {len(value)}")
    items = tuple(_as_type(name, kind, v) for v in value)
    low, high = bound.low, bound.high
    if any(not low <= v < high for v in items):
        raise ConfigError(f"{name} must each be in [{low:g}, {high:g}), got {show(list(items))}")
    return items


def _as_type(name: str, kind: Any, value: Any) -> Any:
    """`value` as a plain bool, int, float, str or choice; an integral float becomes an int."""
    if get_origin(kind) in (Union, types.UnionType):  # an optional field: None or the type
        if value is None and type(None) in get_args(kind):
            return None
        (kind,) = (a for a in get_args(kind) if a is not type(None))
    if kind is bool:
        if not isinstance(value, bool):
            raise ConfigError(f"{name} must be true or false, got {show(value)}")
        return value
    if kind in (int, float):
        return _as_number(name, kind, value)
    return _as_choice(name, kind, value)


def _as_number(name: str, kind: type, value: Any) -> int | float:
    """A finite float, or an int (an integral float becomes one)."""
    number = _finite(value)
    if kind is float:
        if number is None:
            raise ConfigError(f"{name} must be a finite number, got {show(value)}")
        return number
    if isinstance(value, numbers.Integral) and not isinstance(value, bool):
        return int(value)
    if number is None or not number.is_integer():
        raise ConfigError(f"{name} must be an integer, got {show(value)}")
    return int(number)


def _as_choice(name: str, kind: Any, value: Any) -> str:
    """A string field: one of a Literal's words, a registry's names, or any string."""
    if get_origin(kind) is Literal:
        choices: tuple[str, ...] | None = get_args(kind)
    elif kind is str:
        choices = _STRING_CHOICES[name]() if name in _STRING_CHOICES else None
    else:
        raise TypeError(f"{name}: no validation for a field of type {kind!r}")
    if not isinstance(value, str) or (choices is not None and value not in choices):
        # YAML reads unquoted off/no/none/null as false or null
        hint = " (quote it in YAML)" if value is None or isinstance(value, bool) else ""
        expected = f"one of {', '.join(choices)}" if choices is not None else "a string"
        raise ConfigError(f"{name} must be {expected}, got {show(value)}{hint}")
    return value


def _finite(value: Any) -> float | None:
    """`value` as a finite float if it is a real number (not a bool or string), else None."""
    if isinstance(value, bool) or not isinstance(value, numbers.Real):
        return None
    try:
        number = float(value)
    except (OverflowError, ValueError):
        return None
    return number if math.isfinite(number) else None


def _spec_default(key: str, value: Any) -> Any:
    """A user value given plainly or as BoxMOT's `{default: VALUE, ...}` -> the value."""
    if not isinstance(value, dict):
        return value
    if "default" not in value or not set(value) <= _SPEC_KEYS:
        raise ConfigError(f"{key}: expected a value or {{default: VALUE}}, got {show(value)}")
    return value["default"]


_SECTIONS: dict[str, type[Section]] = {
    kind.name: kind
    for kind in (Detections, First, Appearance, Second, Low, Unconfirmed, Loose, MotionReid)
    + (Leftover, Lifecycle, Gaps, Smoothing, Crossings, Refinds, Occlusion, Motion)
}


def _hints(extras: bool) -> dict[str, Any]:
    """Each top-level field's and `SECTION.key`'s annotation."""
    top = get_type_hints(TrackerConfig, include_extras=extras)
    out = {name: hint for name, hint in top.items() if name not in _SECTIONS}
    for section, kind in _SECTIONS.items():
        hints = get_type_hints(kind, include_extras=extras)
        out.update({f"{section}.{f.name}": hints[f.name] for f in dataclasses.fields(kind)})
    return out


_TYPES: dict[str, Any] = _hints(extras=False)
_TYPES["track_flow"] = bool  # removed, read as motion.model flow (_flow_as_model)
# Each field's bounds, from its annotation (Range).
_BOUNDS: dict[str, Range] = {
    name: meta
    for name, hint in _hints(extras=True).items()
    for meta in getattr(hint, "__metadata__", ())
    if isinstance(meta, Range)
}
_FIELD_DEFAULTS: dict[str, Any] = {
    **{f.name: _default(f) for f in dataclasses.fields(TrackerConfig) if f.name not in _SECTIONS},
    **{
        f"{section}.{f.name}": f.default
        for section, kind in _SECTIONS.items()
        for f in dataclasses.fields(kind)
    },
}
# The sections that may be off (None), the key that turns each on, and the value that meant
# "off" before the sections (what a flat read of an off section's key gives).
_SWITCHES = {
    "loose": "thresh",
    "leftover": "thresh",
    "occlusion": "cover",
    "motion_reid": "gate",
    "gaps": "max_frames",
    "smoothing": "lag",
    "crossings": "threshold",
    "refinds": "size",
}
_OFF = {
    "loose.thresh": 0.0,
    "leftover.thresh": 0.0,
    "occlusion.cover": 1.0,
    "motion_reid.gate": 0.0,
    "gaps.max_frames": 0,
    "smoothing.lag": 0,
    "crossings.threshold": 0.0,
    "refinds.size": 0.0,
}
_OFF["lifecycle.birth_overlap"] = 1.0  # None in its section, which is never off
# The flat names of before the sections -> `SECTION.key` (a name the same in both is top-level).
_FLAT: dict[str, str] = {
    "track_high_thresh": "detections.high_thresh",
    "track_low_thresh": "detections.low_thresh",
    "max_detections": "detections.max_per_frame",
    "iou_buffer": "detections.iou_buffer",
    "class_aware": "detections.class_aware",
    **{name: f"lifecycle.{name}" for name in ("new_track_thresh", "min_hits", "backfill")},
    "track_buffer": "lifecycle.track_buffer",
    "camera_motion": "motion.camera",
    "output_box": "motion.output_box",
    "first_association": "first.association",
    "first_iou_thresh": "first.iou_thresh",
    "fuse_score_first": "first.fuse_score",
    "delta_first": "first.delta",
    "unconfirmed_first": "first.unconfirmed_first",
    "unconfirmed_margin": "first.unconfirmed_margin",
    "appearance_metric": "appearance.metric",
    "appearance_weight": "appearance.weight",
    "appearance_gate": "appearance.gate",
    **{
        name: f"appearance.{name}"
        for name in ("k1", "k2", "lambda_r", "alphas", "distinct_prototypes")
        + ("renormalise_prototypes", "update_bank_on_low")
    },
    "second_thresh": "second.thresh",
    "second_gate": "second.gate",
    "fuse_score_second": "second.fuse_score",
    "delta_second": "second.delta",
    "third_thresh": "low.thresh",
    "third_on_lost": "low.on_lost",
    "unconfirmed_thresh": "unconfirmed.thresh",
    "unconfirmed_buffer": "unconfirmed.buffer",
    "loose_thresh": "loose.thresh",
    "leftover_thresh": "leftover.thresh",
    **{
        name: f"lifecycle.{name}"
        for name in ("miss_grace", "birth_overlap", "birth_overlap_metric", "duplicate_iou")
    },
    **{
        f"occlusion_{name}": f"occlusion.{name}"
        for name in ("cover", "frames", "window", "rollback", "damping", "enlarge")
    },
    "motion_model": "motion.model",
    **{
        name: f"motion.{name}"
        for name in ("nsa", "aspect_noise", "noise_adaptation")
        + ("noise_scale_min", "noise_scale_max", "lost_motion")
    },
}
# Fields whose choices are a registry's names (a new entry there needs no change here).
_STRING_CHOICES: dict[str, Any] = {
    "motion.camera": camera_motion_names,
    "motion.model": motion_model_names,
}
_SPEC_KEYS = frozenset({"default", "type", "range", "options"})  # BoxMOT's per-key spec
