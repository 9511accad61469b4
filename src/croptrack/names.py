"""The names the CLI's options show, gathered here for the commands. Light: `croptrack --help`
imports this module, which loads the registries' names (each beside its package, standard
library only) but not NumPy, YAML or the tracker."""

from __future__ import annotations

from croptrack.appearance import DEFAULT_EMBEDDER as DEFAULT_EMBEDDER
from croptrack.appearance import EMBEDDERS as EMBEDDERS
from croptrack.presets import PRESETS as PRESETS

# Evaluation (croptrack.eval): the TrackEval metrics shown, and the frames a track id needs to
# be counted as an object by `track`, `demo` and `eval` by default.
METRIC_KEYS = ("HOTA", "DetA", "AssA", "MOTA", "IDF1", "IDP", "IDR", "IDsw", "Frag")
DEFAULT_MIN_TRACK_LENGTH = 5

# Synthetic benchmark (croptrack.data.synth): scene presets and camera motions.
SYNTH_PRESETS = ("cotton", "grapes")
CAMERA_MODES = ("row", "robot", "drone")
