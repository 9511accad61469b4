"""`croptrack --help` stays fast: the CLI imports no heavy module until a command runs."""

from __future__ import annotations

import ast
import json
import subprocess
import sys

HEAVY = ("numpy", "yaml", "pydantic", "matplotlib", "scipy", "cv2", "onnxruntime", "onnx", "torch",
         "dask", "distributed", "trackeval", "pandas")  # fmt: skip

SCRIPT = """
import contextlib, io, json, sys
import croptrack.cli
after_import = sorted(m for m in {heavy} if m in sys.modules)
sys.argv = ["croptrack", *{args}]
with contextlib.redirect_stdout(io.StringIO()) as shown:
    try:
        croptrack.cli.main()
    except SystemExit:
        pass
after_help = sorted(m for m in {heavy} if m in sys.modules)
print(json.dumps([after_import, after_help, "Usage" in shown.getvalue()]))
"""


def _loaded(*args: str) -> tuple[list[str], list[str], bool]:
    script = SCRIPT.format(heavy=HEAVY, args=list(args))
    out = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True, check=True)
    after_import, after_help, usage = json.loads(out.stdout.strip().splitlines()[-1])
    return after_import, after_help, usage


def test_cli_import_and_help_load_no_heavy_module() -> None:
    after_import, after_help, usage = _loaded("--help")
    assert after_import == [] and after_help == [] and usage


def test_command_help_loads_no_heavy_module() -> None:
    for command in (["track"], ["experiment", "compare"]):
        after_import, after_help, usage = _loaded(*command, "--help")
        assert after_help == [] and usage, command


def test_the_package_is_light_and_its_names_still_import() -> None:
    script = (
        f"import sys, croptrack; light = not {set(HEAVY)} & set(sys.modules); "
        "from croptrack import PRESETS, CropTrack, TrackerConfig; "
        "print(light, CropTrack.__name__, TrackerConfig.__name__, 'default' in PRESETS)"
    )
    out = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True, check=True)
    assert out.stdout.split() == ["True", "CropTrack", "TrackerConfig", "True"]


def test_the_cli_names_are_light_and_written_once() -> None:
    """croptrack.names (what the options show) imports nothing heavy, only the light registries
    of the names it shows, and the modules that give the names their meaning re-export the same
    objects (one definition each)."""
    script = (
        "import sys, croptrack.names; "
        f"print(sorted({set(HEAVY)} & set(sys.modules)), "
        "sorted(m for m in sys.modules if m.startswith('croptrack')))"
    )
    out = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True, check=True)
    heavy, _, loaded = out.stdout.partition(" ")
    light = ("appearance", "errors", "names", "presets", "registry")
    assert heavy == "[]"
    assert ast.literal_eval(loaded) == ["croptrack", *(f"croptrack.{m}" for m in light)]

    from croptrack import appearance, config, names
    from croptrack import eval as evaluation
    from croptrack.data import synth

    assert config.PRESETS is names.PRESETS
    assert appearance.EMBEDDERS is names.EMBEDDERS
    assert appearance.DEFAULT_EMBEDDER is names.DEFAULT_EMBEDDER
    assert evaluation.METRIC_KEYS is names.METRIC_KEYS
    assert evaluation.DEFAULT_MIN_TRACK_LENGTH is names.DEFAULT_MIN_TRACK_LENGTH
    assert synth.PRESETS is names.SYNTH_PRESETS
    assert synth.CAMERA_MODES is names.CAMERA_MODES
