"""TrackerConfig: every parameter of the tracker, validated once, with the paper's defaults.

Presets live in `croptrack/presets/*.yaml` in BoxMOT's shape: each key has a `default` and,
where it is worth tuning, a `type` and a `range` (or `options`), so one file gives both the
defaults and the search space. A preset may `inherit` another and override some keys.
"""

from __future__ import annotations

import dataclasses
import math
import numbers
import reprlib
import types
from collections.abc import Iterable, Mapping
from dataclasses import dataclass
from importlib import resources
from pathlib import Path
from typing import Annotated, Any, Literal, Union, get_args, get_origin, get_type_hints

import yaml

from croptrack.cmc import camera_motion_names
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
OverlapMetric = Literal["iou", "diou"]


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
class TrackerConfig:
    """All tracker parameters. The defaults are the best configuration measured on field-like
    video (moving camera, 5-30 fps, noisy detections; docs/results.md): the paper's CropTrack
    (the `croptrack` preset, Algorithm 1) with camera-motion compensation, looser gates and
    process noise adapted to the video.
    Each departure from the paper is marked where it is set. Every default is written here
    once; a preset file (`croptrack/presets/`) holds only its differences and search ranges."""

    # Detection split (Algorithm 1, lines 3-10) and track birth.
    track_high_thresh: Unit = 0.45  # tau: D_high has score > tau (paper 0.6)
    track_low_thresh: Unit = 0.1  # ByteTrack's floor: detections at or below it are dropped
    new_track_thresh: Unit = 0.45  # unmatched D_high at or above this start tracks (paper 0.6)
    # First association: ByteTrack's IoU matching ('iou'), or the paper's one-to-many candidates
    # with greedy ('greedy', paper) or Hungarian resolution of the fused appearance cost. On
    # look-alike crops appearance there only adds swaps; it re-identifies lost tracks instead.
    first_association: FirstAssociation = "iou"  # paper: greedy
    first_iou_thresh: Unit = 0.8  # candidates have IoU distance below this (IoU > 0.2)
    fuse_score_first: bool = False  # ByteTrack multiplies IoU similarity by the score
    # Appearance: which distance the appearance steps use ('none' = motion only, ByteTrack).
    appearance_metric: AppearanceMetric = "cosine"  # paper: reranking (as good, 2.5x slower)
    appearance_weight: Unit = 0.75  # lambda in C = lambda C_a + (1 - lambda) C_m
    appearance_gate: Distance2 = 0.5  # cosine distance above which appearance is ignored
    delta_first: Pixels = 600.0  # spatial gate (px) on the first association
    delta_second: Pixels = 600.0  # spatial gate (px) on the second association
    k1: Neighbours = 20
    k2: Neighbours = 6
    lambda_r: Unit = 0.3
    # Second association: fused cost, Hungarian.
    second_thresh: Distance2 = 0.8
    second_gate: SecondGate = "mahalanobis"  # also gate pairs by the Kalman prediction
    fuse_score_second: bool = False
    # Third association (ByteTrack's low-score step) and unconfirmed tracks, IoU distance.
    third_thresh: Unit = 0.9  # IoU distance (paper 0.5)
    third_on_lost: bool = False  # low-score detections may also revive lost tracks
    unconfirmed_thresh: Unit = 0.9  # IoU distance (paper 0.7)
    unconfirmed_first: bool = True  # unconfirmed tracks join the first association (paper: no)
    # There, an unconfirmed track's IoU distance counts this much more: the short track of a
    # jittered or false box beside an object takes the object's box only when it overlaps it
    # clearly better than the object's own track (paper: no such competition, so 0).
    unconfirmed_margin: Unit = 0.1
    # Loose pass: tracks left after the low-score step take the high detections left, IoU
    # distance below this (IoU > 0.1): a low frame rate's overlaps, after a better-overlapping
    # low-score box could claim its track. 0 = no such pass (paper).
    loose_thresh: Unit = 0.9
    iou_buffer: Annotated[float, Range(0.0, 2.0)] = 0.0  # C-BIoU: boxes grown by this share
    # EMA prototype bank (eq. 7): momenta in [0, 1) (a momentum of 1 never learns).
    alphas: Annotated[tuple[float, ...], Range(0.0, 1.0, length=(1, 16))] = (0.1, 0.5, 0.9)
    distinct_prototypes: bool = True  # a new track's bank holds one prototype, not P copies
    renormalise_prototypes: bool = True
    update_bank_on_low: bool = False
    # Leftover stage (PineSORT): detections left by every step, high and low, against the tracks
    # left, by DIoU distance (1 - IoU plus the centre distance's share of the enclosing box's).
    leftover_thresh: Distance2 = 0.0  # pairs match below this DIoU distance; 0 = no such stage
    # Track life. ByteTrack: a track is shown from its second match, dies unconfirmed on a miss.
    # An id is shown from its `min_hits`-th match (birth included; paper, ByteTrack: 2), and
    # runs that write files (or video) then show it from its birth (croptrack.backfill; paper:
    # no), each frame held back `confirm_window` frames. Together: every track that reaches 3
    # matches, whole; the tracks of false boxes and of a jittered box's echo, never.
    min_hits: Annotated[int, Range(1, 1000)] = 3
    backfill: bool = True
    unconfirmed_buffer: Frames = 2  # a missed new track waits this long (paper 0: removed)
    miss_grace: Frames = 0  # an unmatched track stays tracked this long before it is lost
    birth_overlap: Unit = 1.0  # no new track overlapping an alive one more than this (1 = off)
    birth_overlap_metric: OverlapMetric = "iou"
    # Occlusion-aware restoration (FastTracker): an unmatched track whose predicted box is covered
    # by a matched track's box stays tracked longer, its velocity rolled back and damped and its
    # box enlarged, so that it is found again where it went behind its neighbour.
    occlusion_cover: Unit = 1.0  # share of its area covered to count as occluded (1 = off)
    occlusion_frames: Frames = 10  # an occluded track stays tracked this long
    occlusion_window: Frames = 40  # a lost track occluded this recently is kept
    occlusion_rollback: Annotated[int, Range(0, 30)] = 5  # velocity of this many updates ago
    occlusion_damping: Unit = 0.89  # then multiplied by this
    occlusion_enlarge: Annotated[float, Range(1.0, 4.0)] = 1.1  # box height (aspect kept) x this
    # Motion.
    # croptrack.motion: velocity (the paper's), position (AgriSORT), flow (NTrack) or a plug-in's.
    motion_model: str = "velocity"
    track_flow: bool = False  # the dense flow (motion model `flow`) over `motion_model`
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
    lost_motion: LostMotion = "own"  # a lost track moves by: own velocity, none, its neighbours'
    track_buffer: Annotated[int, Range(1, 100_000)] = 60  # frames at 30 fps (2 s; paper 30)
    frame_rate: Annotated[float, Range(1e-3, 10_000.0)] = 30.0
    duplicate_iou: Unit = 0.15  # tracked/lost pairs closer than this IoU distance are merged
    camera_motion: str = "auto"  # estimator (croptrack.cmc): frames, else boxes (paper: none)
    # Bounded work: a frame's boxes beyond this many are dropped, lowest scores first (said
    # once), and so are the unmatched tracks beyond this many, longest unmatched first: every
    # association matrix is then at most (3 x this) x this, whatever the input. Real frames are
    # far under it (the benchmark data: at most 42 boxes a frame).
    max_detections: Annotated[int, Range(1, 10_000)] = 1000
    # Output.
    # The written box: the Kalman-filtered one smooths a noisy detector's jitter (under NSA a
    # confident box moves it most). Paper: the matched detection's box.
    output_box: OutputBox = "kalman"
    class_aware: bool = False  # only match detections and tracks of the same class

    def __post_init__(self) -> None:
        # Each value is stored as its annotated type (20.0 -> 20 for an int field): a float
        # where an int belongs passes range checks and only fails mid-run, as an array index.
        for f in dataclasses.fields(self):
            object.__setattr__(self, f.name, _check_value(f.name, getattr(self, f.name)))
        flow = self.track_flow or self.motion_model == "flow"
        if flow and self.camera_motion != "none":
            raise ConfigError(
                "the dense flow (track_flow, motion_model flow) already moves tracks with the "
                "camera: set camera_motion to none "
                f"(got {self.camera_motion!r})"
            )
        if self.track_low_thresh > self.track_high_thresh:
            raise ConfigError(
                f"track_low_thresh ({self.track_low_thresh}) must not exceed "
                f"track_high_thresh ({self.track_high_thresh})"
            )

    @property
    def max_time_lost(self) -> int:
        """Frames a lost track is kept: the track buffer scaled to the sequence frame rate."""
        return max(1, self.frames(self.track_buffer))

    @property
    def unconfirmed_wait(self) -> int:
        """Frames a missed new track waits as lost: the unconfirmed buffer scaled to the
        sequence frame rate, at least one; 0 without the buffer (removed at its first miss)."""
        return max(1, self.frames(self.unconfirmed_buffer)) if self.unconfirmed_buffer else 0

    @property
    def confirm_window(self) -> int:
        """Frames from a new track's first match to its confirmation, at most: `min_hits` - 1
        more matches, each at most `unconfirmed_wait` missed frames after the last (the next
        frame without the buffer). How long `backfill` holds a frame back."""
        return (self.min_hits - 1) * (self.unconfirmed_wait + 1)

    def frames(self, at_30fps: int) -> int:
        """A duration given in frames at 30 fps, in frames of this sequence's frame rate."""
        return int(round(self.frame_rate / 30.0 * at_30fps))

    def replace(self, **changes: Any) -> TrackerConfig:
        """A copy with some fields changed (validated again)."""
        unknown = set(changes) - {f.name for f in dataclasses.fields(self)}
        if unknown:
            raise ConfigError(f"unknown tracker parameter(s): {', '.join(sorted(unknown))}")
        return dataclasses.replace(self, **changes)

    def to_dict(self) -> dict[str, Any]:
        """Plain data (YAML/JSON-ready)."""
        out = dataclasses.asdict(self)
        out["alphas"] = list(self.alphas)
        return out

    def to_yaml(self, path: str | Path) -> None:
        """Write the configuration as a plain `key: value` YAML file, atomically."""
        atomic_write_text(path, yaml.safe_dump(self.to_dict(), sort_keys=False))

    @classmethod
    def preset(cls, name: str) -> TrackerConfig:
        """One of PRESETS: the ablation ladder, its variants and the public code's departures."""
        spec = preset_spec(name)  # each default is checked there, at its line
        try:
            return cls(**{k: v["default"] for k, v in spec.items() if "default" in v})
        except ConfigError as exc:  # defaults that conflict (track_low_thresh > high)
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

        `lines` (key -> line of `source`) lets a value's error point at its line.
        """
        values = dict(values)
        base = values.pop("preset", "default")
        known = {f.name for f in dataclasses.fields(cls)}
        unknown = sorted(str(k) for k in set(values) - known)
        if unknown:
            raise ConfigError(f"{source}: unknown key(s) {', '.join(unknown)}")
        plain = {}
        for key, value in values.items():
            where = f"{source}:{lines[key]}" if lines and key in lines else source
            try:
                plain[key] = _check_value(key, _spec_default(key, value))
            except ConfigError as exc:
                raise ConfigError(f"{where}: {exc}") from None
        try:
            return cls.preset(base).replace(**plain)
        except ConfigError as exc:
            raise ConfigError(f"{source}: {exc}") from None

    @classmethod
    def from_yaml(cls, path: str | Path) -> TrackerConfig:
        """Load a user's YAML file (plain `key: value`, or BoxMOT's `key: {default: ...}`)."""
        path = Path(path)
        data, lines = _parse_yaml(_read_config_text(path), str(path))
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


def parse_overrides(items: Iterable[str]) -> dict[str, Any]:
    """`KEY=VALUE` strings (a CLI's `--set`) as plain data, checked against TrackerConfig.

    Values are read as YAML (`0.5`, `true`, `[0.2, 0.8]`) except for choice fields, whose words
    (`none`, `off`) YAML would turn into null or false.
    """
    out: dict[str, Any] = {}
    for item in items:
        key, sep, text = (part.strip() for part in item.partition("="))
        if not sep or not key:
            raise ConfigError(f"--set {_show(item)}: expected KEY=VALUE")
        if key not in _TYPES:
            raise ConfigError(f"--set {_show(item)}: unknown tracker parameter {key!r}")
        if key in out:  # last-wins would silently drop the first
            raise ConfigError(f"--set {_show(item)}: {key} is set twice")
        literal = get_origin(_TYPES[key]) is Literal or _TYPES[key] is str
        try:
            value = text if literal else _compose(text)[0]
            value = _check_value(key, value)
        except yaml.YAMLError as exc:
            problem = _yaml_problem(exc, text)[1]
            raise ConfigError(f"--set {_show(item)}: not a YAML value ({problem})") from None
        except ConfigError as exc:
            raise ConfigError(f"--set {_show(item)}: {exc}") from None
        out[key] = list(value) if isinstance(value, tuple) else value  # plain data, as YAML gives
    TrackerConfig().replace(**out)  # validate once, before any work
    return out


def preset_spec(name: str) -> dict[str, dict[str, Any]]:
    """The preset's keys as BoxMOT-style specs `{default, type?, range?/options?}`, inherited;
    a key the files give no default takes TrackerConfig's."""
    spec = _preset_spec(name, ())
    for key, entry in spec.items():
        if "default" not in entry:
            value = _FIELD_DEFAULTS[key]
            entry["default"] = list(value) if isinstance(value, tuple) else value
    return spec


def _preset_source(name: str) -> str:
    return f"croptrack/presets/{name}.yaml"


def _preset_spec(name: Any, chain: tuple[str, ...]) -> dict[str, dict[str, Any]]:
    """`preset_spec(name)`, reached from the presets in `chain` by `inherit` (a cycle would
    recurse until Python's limit)."""
    if not isinstance(name, str) or name not in PRESETS:
        via = f"{_preset_source(chain[-1])}: inherit: " if chain else ""
        raise ConfigError(f"{via}unknown preset {_show(name)}; choose one of {', '.join(PRESETS)}")
    source = _preset_source(name)
    if name in chain:  # named by the file whose `inherit` closes the cycle
        cycle = " -> ".join((*chain, name))
        raise ConfigError(f"{_preset_source(chain[-1])}: inherit cycle {cycle}")
    raw_bytes = resources.files("croptrack.presets").joinpath(f"{name}.yaml").read_bytes()
    raw, lines = _parse_yaml(_decode(raw_bytes, source), source)
    raw = raw if raw is not None else {}
    if not isinstance(raw, dict):
        raise ConfigError(f"{source}: expected a mapping of parameter names to specs")
    parent = raw.pop("inherit", None)
    spec = _preset_spec(parent, (*chain, name)) if parent is not None else {}
    for key, value in raw.items():
        where = f"{source}:{lines[key]}" if key in lines else source  # merged (<<) keys: none
        if key not in _TYPES:
            raise ConfigError(f"{where}: unknown tracker parameter {_show(key)}")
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
    """The tunable keys of a preset (those with a `range` or `options`)."""
    return {k: v for k, v in preset_spec(name).items() if "range" in v or "options" in v}


def _check_value(name: str, value: Any) -> Any:
    """`value` for field `name` as its annotated type, within bounds; ConfigError naming it.

    Strict on purpose: YAML and `--set` give `20.0`, `'0'` or `{0.2: a}` as readily as the
    intended value, and a wrong type passes a range check only to fail mid-run.
    """
    kind = _TYPES[name]
    if get_origin(kind) is tuple:
        return _check_items(name, get_args(kind)[0], value)
    value = _as_type(name, kind, value)
    if isinstance(value, int | float) and not isinstance(value, bool):
        bound = _BOUNDS.get(name)
        lo, hi = (bound.low, bound.high) if bound is not None else (-math.inf, math.inf)
        if not lo <= value <= hi:
            raise ConfigError(f"{name} must be in [{lo}, {hi}], got {_show(value)}")
    return value


def _check_items(name: str, kind: Any, value: Any) -> tuple[Any, ...]:
    """A `tuple[kind, ...]` field: a list or tuple (not a string or mapping) of `kind`."""
    if not isinstance(value, list | tuple):
        raise ConfigError(f"{name} must be a list of numbers, got {_show(value)}")
    bound = _BOUNDS.get(name, Range(-math.inf, math.inf))
    lo, hi = bound.length or (0, 1000)
    if not lo <= len(value) <= hi:
        raise ConfigError(f"{name} must hold {lo} to {hi} values, got {len(value)}")
    items = tuple(_as_type(name, kind, v) for v in value)
    low, high = bound.low, bound.high
    if any(not low <= v < high for v in items):
        raise ConfigError(f"{name} must each be in [{low:g}, {high:g}), got {_show(list(items))}")
    return items


def _as_type(name: str, kind: Any, value: Any) -> Any:
    """`value` as a plain bool, int, float, str or choice; an integral float becomes an int."""
    if get_origin(kind) in (Union, types.UnionType):  # an optional field: None or the type
        if value is None and type(None) in get_args(kind):
            return None
        (kind,) = (a for a in get_args(kind) if a is not type(None))
    if kind is bool:
        if not isinstance(value, bool):
            raise ConfigError(f"{name} must be true or false, got {_show(value)}")
        return value
    if kind in (int, float):
        return _as_number(name, kind, value)
    return _as_choice(name, kind, value)


def _as_number(name: str, kind: type, value: Any) -> int | float:
    """A finite float, or an int (an integral float becomes one)."""
    number = _finite(value)
    if kind is float:
        if number is None:
            raise ConfigError(f"{name} must be a finite number, got {_show(value)}")
        return number
    if isinstance(value, numbers.Integral) and not isinstance(value, bool):
        return int(value)
    if number is None or not number.is_integer():
        raise ConfigError(f"{name} must be an integer, got {_show(value)}")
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
        raise ConfigError(f"{name} must be {expected}, got {_show(value)}{hint}")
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
        raise ConfigError(f"{key}: expected a value or {{default: VALUE}}, got {_show(value)}")
    return value["default"]


def _show(value: Any) -> str:
    """repr(value), cut short: a message stays one readable line whatever the input, and a
    YAML alias bomb (a few lines naming 9^n shared items) is not walked whole to show it."""
    try:
        text = _REPR.repr(value)
    except ValueError:  # an int past Python's 4300-digit str() limit
        text = f"<{type(value).__name__} too long to show>"
    return text if len(text) <= 80 else f"{text[:76]}...{text[-1]}"


class _KeyProblem(yaml.constructor.ConstructorError):
    """A mapping key that is not a string, or appears twice."""


class _StrictLoader(yaml.SafeLoader):
    """SafeLoader whose mappings have string keys, each once: YAML's last-wins would silently
    drop the first of two values, and `1: 2` or `~: 2` cannot name a parameter."""

    def __init__(self, stream: str) -> None:
        super().__init__(stream)
        self.nodes, self.depth = 0, 0

    def fetch_flow_collection_start(self, token_class: type[yaml.Token]) -> None:
        """Stop at the nesting limit while scanning: the scanner looks up to 1024 characters
        ahead at a cost that grows with the depth (3,000 `[` took 3 s, 45 s traced)."""
        if self.flow_level >= _MAX_CONFIG_DEPTH:
            problem = f"nested too deeply (more than {_MAX_CONFIG_DEPTH} levels)"
            raise yaml.scanner.ScannerError(None, None, problem, self.get_mark())
        super().fetch_flow_collection_start(token_class)

    def compose_node(self, parent: yaml.Node | None, index: Any) -> yaml.Node:
        """Count nodes and depth as they are read: PyYAML spends ~50 us on a node, so a long
        list would take seconds, and deep block nesting would recurse to Python's limit."""
        self.nodes += 1
        problem = None
        if self.nodes > _MAX_CONFIG_NODES:
            problem = f"more than {_MAX_CONFIG_NODES} values; not a configuration"
        elif self.depth >= _MAX_CONFIG_DEPTH:
            problem = f"nested too deeply (more than {_MAX_CONFIG_DEPTH} levels)"
        if problem is not None:
            raise yaml.composer.ComposerError(None, None, problem, self.peek_event().start_mark)
        self.depth += 1
        try:
            return super().compose_node(parent, index)
        finally:
            self.depth -= 1

    def construct_object(self, node: yaml.Node, deep: bool = False) -> Any:
        """Only plain values, lists and mappings: other tags (`!!set`, `!!binary`, `!!python/...`)
        are no parameter's type, and a scalar PyYAML cannot convert (`2001-13-45`, `!!bool
        maybe`, a 5000-digit int) raises ValueError, KeyError or AttributeError, not YAMLError."""
        kind = _NODE_KINDS.get(node.tag)
        tag = node.tag.replace("tag:yaml.org,2002:", "!!")
        if kind is None or not isinstance(node, kind):
            problem = f"tag {_show(tag)} on a {node.id} is not allowed in a configuration"
            raise yaml.constructor.ConstructorError(None, None, problem, node.start_mark)
        try:
            return super().construct_object(node, deep)
        except (ValueError, KeyError, AttributeError, TypeError, OverflowError) as exc:
            problem = f"cannot read {_show(node.value)} as {tag} ({_show(str(exc))[1:-1]})"
            raise yaml.constructor.ConstructorError(None, None, problem, node.start_mark) from None

    def construct_mapping(self, node: yaml.MappingNode, deep: bool = False) -> dict[Any, Any]:
        seen: dict[str, int] = {}
        for key_node, _ in node.value:
            if key_node.tag == "tag:yaml.org,2002:merge":
                continue
            line = key_node.start_mark.line + 1
            if key_node.tag != "tag:yaml.org,2002:str":
                shown = key_node.value if isinstance(key_node, yaml.ScalarNode) else key_node.id
                problem = f"key {_show(shown)} is not a string"
                raise _KeyProblem(None, None, problem, key_node.start_mark)
            if key_node.value in seen:
                first = seen[key_node.value]
                problem = f"duplicate key {_show(key_node.value)} (first on line {first})"
                raise _KeyProblem(None, None, problem, key_node.start_mark)
            seen[key_node.value] = line
        return super().construct_mapping(node, deep)


def _compose(text: str) -> tuple[Any, yaml.Node | None]:
    """(data, root node) of one YAML document, read with _StrictLoader."""
    loader = _StrictLoader(text)
    try:
        node = loader.get_single_node()
        return (loader.construct_document(node) if node is not None else None), node
    except RecursionError:
        raise yaml.YAMLError("nested too deeply") from None
    finally:
        loader.dispose()


def _yaml_problem(exc: yaml.YAMLError, text: str) -> tuple[int | None, str]:
    """(line, one-line problem) of a YAML error (PyYAML's own message spans several lines)."""
    if isinstance(exc, yaml.MarkedYAMLError) and exc.problem:
        line = exc.problem_mark.line + 1 if exc.problem_mark is not None else None
        return line, exc.problem
    if isinstance(exc, yaml.reader.ReaderError):
        line = text.count("\n", 0, exc.position) + 1
        return line, f"unacceptable character #x{exc.character:04x}"
    return None, (str(exc).splitlines() or ["not valid YAML"])[0]


def _parse_yaml(text: str, source: str) -> tuple[Any, dict[str, int]]:
    """(data, line of each top-level key) of a configuration's YAML; ConfigError at file:line."""
    try:
        data, node = _compose(text)
    except yaml.YAMLError as exc:
        line, problem = _yaml_problem(exc, text)
        where = f"{source}:{line}" if line is not None else source
        prefix = "" if isinstance(exc, _KeyProblem) else "not valid YAML: "
        raise ConfigError(f"{where}: {prefix}{problem}") from None
    lines = {}
    if isinstance(node, yaml.MappingNode):
        lines = {k.value: k.start_mark.line + 1 for k, _ in node.value}
    return data, lines


def _read_config_text(path: Path) -> str:
    """A configuration file's text: UTF-8 (a BOM is allowed), at most _MAX_CONFIG_BYTES."""
    try:
        with path.open("rb") as fh:
            raw = fh.read(_MAX_CONFIG_BYTES + 1)
    except OSError as exc:
        raise ConfigError(f"{path}: cannot read ({exc.strerror or exc})") from None
    return _decode(raw, str(path))


def _decode(raw: bytes, source: str) -> str:
    """A configuration's bytes as UTF-8 text (a BOM is allowed), at most _MAX_CONFIG_BYTES;
    else ConfigError naming `source`."""
    if len(raw) > _MAX_CONFIG_BYTES:
        raise ConfigError(f"{source}: larger than {_MAX_CONFIG_BYTES} bytes; not a configuration")
    try:
        return raw.decode("utf-8-sig")
    except UnicodeDecodeError as exc:
        line = raw.count(b"\n", 0, exc.start) + 1
        problem = f"not UTF-8 text (byte 0x{raw[exc.start]:02x})"
        raise ConfigError(f"{source}:{line}: {problem}") from None


_TYPES: dict[str, Any] = get_type_hints(TrackerConfig)
_REPR = reprlib.Repr()  # bounded work: at most 6 items a level, 3 levels deep
_REPR.maxlevel, _REPR.maxstring, _REPR.maxother = 3, 80, 80
# Fields whose choices are a registry's names (a new entry there needs no change here).
_STRING_CHOICES: dict[str, Any] = {
    "camera_motion": camera_motion_names,
    "motion_model": motion_model_names,
}
_SPEC_KEYS = frozenset({"default", "type", "range", "options"})  # BoxMOT's per-key spec
# YAML tags a configuration may hold, and the node each belongs on (`!!map [1]` is a TypeError).
_NODE_KINDS: dict[str, type[yaml.Node]] = {
    **{
        f"tag:yaml.org,2002:{t}": yaml.ScalarNode
        for t in ("str", "int", "float", "bool", "null", "timestamp")
    },
    "tag:yaml.org,2002:seq": yaml.SequenceNode,
    "tag:yaml.org,2002:map": yaml.MappingNode,
}
# A configuration is a few hundred bytes and values, three levels deep; refuse to parse a dump
# (PyYAML reads about a megabyte, or 20,000 values, a second).
_MAX_CONFIG_BYTES, _MAX_CONFIG_NODES, _MAX_CONFIG_DEPTH = 1 << 16, 1_000, 20  # presets: <= 273
_FIELD_DEFAULTS: dict[str, Any] = {f.name: f.default for f in dataclasses.fields(TrackerConfig)}
# Each field's bounds, from its annotation (Range).
_BOUNDS: dict[str, Range] = {
    name: meta
    for name, hint in get_type_hints(TrackerConfig, include_extras=True).items()
    for meta in getattr(hint, "__metadata__", ())
    if isinstance(meta, Range)
}
