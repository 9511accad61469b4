"""`--detector module:callable`: a user's own detector function, imported by name."""

from __future__ import annotations

import importlib
import os
import sys
import types
from typing import Any

from croptrack.detectors.checks import Detector
from croptrack.errors import ConfigError


def _import_plugin(name: str) -> Any:
    """Import plug-in module `name` from sys.path, else from the current folder.

    The `croptrack` script's sys.path holds its own bin folder, not the folder it is run in
    (unlike `python -m`), so `detect.py` beside the user's video was not found without
    PYTHONPATH. The folder is put first only for this import and taken away after, so that a
    stray file there (`cv2.py`) cannot shadow a library imported later; installed modules win
    because sys.path is tried first.
    """
    try:
        return importlib.import_module(name)
    except ModuleNotFoundError as exc:
        cwd = os.getcwd()
        if exc.name != name.partition(".")[0] or cwd in sys.path:
            raise
    sys.path.insert(0, cwd)
    try:
        importlib.invalidate_caches()  # a file written since the last import is seen
        return importlib.import_module(name)
    finally:
        if cwd in sys.path:
            sys.path.remove(cwd)


def plugin(spec: str) -> Detector:
    """The callable `spec` ("module:callable") names; ConfigError naming `spec` if the names
    are not Python names (`.mydet`, a relative import, has no package to be relative to), the
    module does not import (or fails while importing), has no such callable, or it is a
    built-in function (`os:system`, `builtins:print`: never a detector, only a typo's harm)."""
    module_name, _, attr = spec.partition(":")
    if not (attr.isidentifier() and all(p.isidentifier() for p in module_name.split("."))):
        raise ConfigError(
            f"--detector {spec!r}: expected module:callable with Python names "
            "(e.g. mydet:detect or pkg.mydet:detect, no leading dot or path)"
        )
    try:
        module = _import_plugin(module_name)
    except ImportError as exc:
        raise ConfigError(f"--detector {spec!r}: cannot import {module_name!r} ({exc})") from None
    except Exception as exc:  # the plug-in's own code failed while importing
        reason = f"{type(exc).__name__}: {exc}".splitlines()[0]
        raise ConfigError(f"--detector {spec!r}: importing it failed ({reason})") from None
    detector = getattr(module, attr, None)
    if not callable(detector):
        raise ConfigError(f"--detector {spec!r}: {module_name} has no callable {attr!r}")
    if isinstance(detector, types.BuiltinFunctionType):  # os:system, builtins:print
        raise ConfigError(
            f"--detector {spec!r}: {module_name}.{attr} is a built-in function, not a detector "
            "(a function of yours: frame -> (N, 6) boxes)"
        )
    return detector
