"""Tracker presets (`TrackerConfig.preset(name)`): one YAML file each in this folder, so a preset
is added by adding its file; `PRESET_FILES` registers every file found here under its stem.

Order, as `--help` and errors list them: `default` (TrackerConfig()) first, then the paper's
ablation ladder bottom-up, then the rest by name (variants, the public code's choices, the
paper's other trackers). Standard library only: the CLI's help lists these names.
"""

from __future__ import annotations

from pathlib import Path

from croptrack.registry import Registry

LADDER = ("default", "bytetrack", "reid", "reranking", "greedy", "croptrack")


def _order(file: Path) -> tuple[int, str]:
    """The ladder's place of a preset file, then its name."""
    return (LADDER.index(file.stem), "") if file.stem in LADDER else (len(LADDER), file.stem)


PRESET_FILES: Registry[Path] = Registry("preset")
for _file in sorted(Path(__file__).parent.glob("*.yaml"), key=_order):
    PRESET_FILES.register(_file.stem, _file)
PRESETS = PRESET_FILES.names()
