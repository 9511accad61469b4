"""TrackerConfig: every parameter of the tracker, validated once, with the paper's defaults.

Presets live in `croptrack/presets/*.yaml` in BoxMOT's shape: each key has a `default` and,
where it is worth tuning, a `type` and a `range` (or `options`), so one file gives both the
defaults and the search space. A preset may `inherit` another and override some keys.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Iterable
from dataclasses import dataclass
from importlib import resources
from pathlib import Path
from typing import Any, Literal, get_args, get_origin, get_type_hints

import yaml

from croptrack.cmc import camera_motion_names
from croptrack.errors import ConfigError

FirstAssociation = Literal["iou", "greedy", "hungarian"]
AppearanceMetric = Literal["none", "cosine", "reranking"]
NSAMode = Literal["off", "paper", "reference"]
OutputBox = Literal["detection", "kalman"]
SecondGate = Literal["none", "mahalanobis"]
LostMotion = Literal["own", "static", "neighbours"]

PRESETS = (
    "default",
    "croptrack",
    "bytetrack",
    "reid",
    "reranking",
    "greedy",
    "hungarian",
    "reference",
)


@dataclass(frozen=True)
class TrackerConfig:
    """All tracker parameters. The defaults are the best configuration measured on field-like
    video (moving camera, 5-30 fps, noisy detections; docs/results.md): the paper's CropTrack
    (the `croptrack` preset, Algorithm 1) with camera-motion compensation and looser gates.
    Each departure from the paper is marked where it is set."""

    # Detection split (Algorithm 1, lines 3-10) and track birth.
    track_high_thresh: float = 0.5  # tau: D_high has score > tau (paper 0.6)
    track_low_thresh: float = 0.1  # ByteTrack's floor: detections at or below it are dropped
    new_track_thresh: float = 0.6  # unmatched D_high at or above this start tracks
    # First association: ByteTrack IoU ('iou') or the paper's one-to-many with greedy resolution.
    first_association: FirstAssociation = "greedy"
    first_iou_thresh: float = 0.9  # candidates have IoU distance below this (IoU > 0.1; paper 0.2)
    fuse_score_first: bool = False  # ByteTrack multiplies IoU similarity by the score
    # Appearance: which distance the appearance steps use ('none' = motion only, ByteTrack).
    appearance_metric: AppearanceMetric = "reranking"
    appearance_weight: float = 0.5  # lambda in C = lambda C_a + (1 - lambda) C_m (paper 0.75)
    appearance_gate: float = 0.5  # cosine distance above which a pair's appearance is ignored
    delta_first: float = 600.0  # spatial gate (px) on the first association
    delta_second: float = 600.0  # spatial gate (px) on the second association
    k1: int = 20
    k2: int = 6
    lambda_r: float = 0.3
    # Second association: fused cost, Hungarian.
    second_thresh: float = 0.8
    second_gate: SecondGate = "mahalanobis"  # also gate pairs by the Kalman prediction
    fuse_score_second: bool = False
    # Third association (ByteTrack's low-score step) and unconfirmed tracks, IoU distance.
    third_thresh: float = 0.9  # IoU distance (paper 0.5)
    third_on_lost: bool = True  # low-score detections may also revive lost tracks (paper: no)
    unconfirmed_thresh: float = 0.9  # IoU distance (paper 0.7)
    unconfirmed_first: bool = True  # unconfirmed tracks join the first association (paper: no)
    iou_buffer: float = 0.0  # C-BIoU: boxes grown by this fraction of w, h per side before IoU
    # EMA prototype bank (eq. 7).
    alphas: tuple[float, ...] = (0.1, 0.5, 0.9)
    distinct_prototypes: bool = True  # a new track's bank holds one prototype, not P copies
    renormalise_prototypes: bool = True
    update_bank_on_low: bool = False
    # Motion.
    nsa: NSAMode = "paper"
    lost_motion: LostMotion = "own"  # a lost track moves by: own velocity, none, its neighbours'
    track_buffer: int = 60  # frames at 30 fps (2 s; paper 30), scaled by frame_rate / 30
    frame_rate: float = 30.0
    duplicate_iou: float = 0.15  # tracked/lost pairs closer than this IoU distance are merged
    camera_motion: str = "auto"  # estimator (croptrack.cmc): frames, else boxes (paper: none)
    # Output.
    output_box: OutputBox = "detection"
    class_aware: bool = False  # only match detections and tracks of the same class

    def __post_init__(self) -> None:
        try:
            object.__setattr__(self, "alphas", tuple(float(a) for a in self.alphas))
        except (TypeError, ValueError):
            raise ConfigError(f"alphas must be a list of numbers, got {self.alphas!r}") from None
        for f in dataclasses.fields(self):
            _check_field(f, getattr(self, f.name))
        if self.track_low_thresh > self.track_high_thresh:
            raise ConfigError(
                f"track_low_thresh ({self.track_low_thresh}) must not exceed "
                f"track_high_thresh ({self.track_high_thresh})"
            )
        if not self.alphas:
            raise ConfigError("alphas must hold at least one momentum")

    @property
    def max_time_lost(self) -> int:
        """Frames a lost track is kept: the track buffer scaled to the sequence frame rate."""
        return max(1, int(round(self.frame_rate / 30.0 * self.track_buffer)))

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
        path = Path(path)
        tmp = path.with_name(f".{path.name}.tmp")
        tmp.write_text(yaml.safe_dump(self.to_dict(), sort_keys=False))
        tmp.replace(path)

    @classmethod
    def preset(cls, name: str) -> TrackerConfig:
        """One of PRESETS: the ablation ladder, its variants and the public code's departures."""
        spec = preset_spec(name)
        return cls(**{k: v["default"] for k, v in spec.items() if "default" in v})

    @classmethod
    def from_dict(cls, values: dict[str, Any], *, source: str = "configuration") -> TrackerConfig:
        """Build from plain data; `preset: NAME` picks the base, unknown keys are rejected."""
        values = dict(values)
        base = values.pop("preset", "default")
        known = {f.name for f in dataclasses.fields(cls)}
        unknown = sorted(set(values) - known)
        if unknown:
            raise ConfigError(f"{source}: unknown key(s) {', '.join(unknown)}")
        plain = {
            k: (v["default"] if isinstance(v, dict) and "default" in v else v)
            for k, v in values.items()
        }
        try:
            return cls.preset(base).replace(**plain)
        except ConfigError as exc:
            raise ConfigError(f"{source}: {exc}") from None

    @classmethod
    def from_yaml(cls, path: str | Path) -> TrackerConfig:
        """Load a user's YAML file (plain `key: value`, or BoxMOT's `key: {default: ...}`)."""
        path = Path(path)
        try:
            data = yaml.safe_load(path.read_text()) or {}
        except yaml.YAMLError as exc:
            raise ConfigError(f"{path}: not valid YAML ({exc})") from None
        if not isinstance(data, dict):
            raise ConfigError(f"{path}: expected a mapping of parameter names to values")
        return cls.from_dict(data, source=str(path))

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
            raise ConfigError(f"--set {item!r}: expected KEY=VALUE")
        if key not in _TYPES:
            raise ConfigError(f"--set {item!r}: unknown tracker parameter {key!r}")
        literal = get_origin(_TYPES[key]) is Literal or _TYPES[key] is str
        out[key] = text if literal else yaml.safe_load(text)
    TrackerConfig().replace(**out)  # validate once, before any work
    return out


def preset_spec(name: str) -> dict[str, dict[str, Any]]:
    """The preset's keys as BoxMOT-style specs `{default, type?, range?/options?}`, inherited."""
    if name not in PRESETS:
        raise ConfigError(f"unknown preset {name!r}; choose one of {', '.join(PRESETS)}")
    text = resources.files("croptrack.presets").joinpath(f"{name}.yaml").read_text()
    raw = yaml.safe_load(text) or {}
    parent = raw.pop("inherit", None)
    spec = preset_spec(parent) if parent else {}
    for key, value in raw.items():
        entry = value if isinstance(value, dict) else {"default": value}
        spec[key] = {**spec.get(key, {}), **entry}
    return spec


def search_space(name: str) -> dict[str, dict[str, Any]]:
    """The tunable keys of a preset (those with a `range` or `options`)."""
    return {k: v for k, v in preset_spec(name).items() if "range" in v or "options" in v}


def _check_field(f: dataclasses.Field, value: Any) -> None:
    name = f.name
    kind = _TYPES[name]
    if kind in (float, int):
        if (
            isinstance(value, bool)
            or not isinstance(value, int | float)
            or not math.isfinite(value)
        ):
            raise ConfigError(f"{name} must be a finite number, got {value!r}")
        if kind is int and int(value) != value:
            raise ConfigError(f"{name} must be an integer, got {value!r}")
        lo, hi = _BOUNDS.get(name, (-math.inf, math.inf))
        if not lo <= value <= hi:
            raise ConfigError(f"{name} must be in [{lo}, {hi}], got {value!r}")
    elif kind is bool:
        if not isinstance(value, bool):
            raise ConfigError(f"{name} must be true or false, got {value!r}")
    elif kind is str:
        choices = _STRING_CHOICES[name]()
        if value not in choices:
            raise ConfigError(f"{name} must be one of {', '.join(choices)}, got {value!r}")
    elif kind == tuple[float, ...]:
        if any(not 0.0 <= a < 1.0 for a in value):
            raise ConfigError(f"alphas must each be in [0, 1), got {list(value)}")
    else:  # a Literal
        choices = get_args(kind)
        if value not in choices:
            raise ConfigError(f"{name} must be one of {', '.join(choices)}, got {value!r}")


_TYPES: dict[str, Any] = get_type_hints(TrackerConfig)
# Fields whose choices are a registry's names (a new entry there needs no change here).
_STRING_CHOICES: dict[str, Any] = {"camera_motion": camera_motion_names}

_UNIT = (0.0, 1.0)
_BOUNDS: dict[str, tuple[float, float]] = {
    "track_high_thresh": _UNIT,
    "track_low_thresh": _UNIT,
    "new_track_thresh": _UNIT,
    "first_iou_thresh": _UNIT,
    "appearance_weight": _UNIT,
    "appearance_gate": (0.0, 2.0),
    "delta_first": (0.0, math.inf),
    "delta_second": (0.0, math.inf),
    "k1": (1, 1000),
    "k2": (1, 1000),
    "lambda_r": _UNIT,
    "second_thresh": (0.0, 2.0),
    "third_thresh": _UNIT,
    "unconfirmed_thresh": _UNIT,
    "track_buffer": (1, 100000),
    "frame_rate": (1e-3, 10000.0),
    "duplicate_iou": _UNIT,
    "iou_buffer": (0.0, 2.0),
}
