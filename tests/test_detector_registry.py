"""The detector registry: each built-in kind is one "module:factory" entry, imported lazily."""

from __future__ import annotations

import sys

import pytest

from croptrack.detectors import DETECTORS, load_detector
from croptrack.errors import ConfigError


@pytest.mark.parametrize("prefix", sorted(DETECTORS))
def test_every_registered_factory_resolves(prefix):
    assert callable(DETECTORS[prefix])


def test_built_in_kinds_are_not_imported_until_asked_for():
    import subprocess

    script = "import sys, croptrack.detectors; print('croptrack.detectors.onnx' in sys.modules)"
    out = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "False"


def test_yolo_without_ultralytics_says_so(monkeypatch):
    monkeypatch.setitem(sys.modules, "ultralytics", None)  # import fails as when not installed
    with pytest.raises(ConfigError, match="needs the ultralytics package"):
        load_detector("yolo:best.pt")


def test_bad_specs_and_plugins():
    with pytest.raises(ConfigError, match="expected module:callable"):
        load_detector("onnx:")
    with pytest.raises(ConfigError, match="cannot import 'no_such_module_xyz'"):
        load_detector("no_such_module_xyz:detect")
    with pytest.raises(ConfigError, match="has no callable 'nope'"):
        load_detector("croptrack.detectors:nope")
    det = load_detector("croptrack.detectors:as_detections")  # any callable is a plug-in
    assert det.source == "croptrack.detectors:as_detections"
