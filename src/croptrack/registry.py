"""One registry class for every kind of named part: embedders, detectors, camera motions,
presets, motion models, association stages.

Each package keeps its registry in its `__init__` and registers its built-in entries there,
one line each, by "module:attribute" path: the entry is imported when its name is first asked
for, so the CLI's `--help` lists every name without importing NumPy, OpenCV or onnxruntime.
Standard library only.
"""

from __future__ import annotations

import importlib
from collections.abc import Callable, Iterator, Mapping, MutableMapping
from typing import Any, TypeVar, overload

from croptrack.errors import ConfigError

T = TypeVar("T")

_MISSING: Any = object()  # an argument not given: a decorator from register, an error from get


class Registry(MutableMapping[str, T]):
    """Names of one `kind` (as its errors say it: "embedder", "camera motion") -> entries.

    An entry is the object itself or, lazily, the "module:attribute" path of one (so a str
    entry is always a path). `Registry(kind, {name: entry, ...})` starts with a package's
    built-ins, `REGISTRY.register(name, entry)` adds one, `@REGISTRY.register(name)` above a
    definition adds that; `get(name)` gives it back (imported on demand) or says the
    known names in one line. Names keep the order they were registered in, which is the order
    `--help` and errors show. As a mapping, `REGISTRY[name] = entry` replaces an entry where
    `register` refuses a name already taken (two plug-ins of one name would hide one silently).
    """

    def __init__(self, kind: str, entries: Mapping[str, T | str] | None = None) -> None:
        self.kind = kind
        self._entries: dict[str, T | str] = {}
        for name, entry in (entries or {}).items():
            self.register(name, entry)

    @overload
    def register(self, name: str) -> Callable[[T], T]: ...

    @overload
    def register(self, name: str, entry: T | str) -> None: ...

    def register(self, name: str, entry: Any = _MISSING) -> Any:
        """Add `entry` (an object, or its "module:attribute" path) as `name`; without `entry`,
        a decorator that adds what it decorates. ConfigError if `name` is taken."""
        if entry is _MISSING:

            def add(obj: T) -> T:
                self.register(name, obj)
                return obj

            return add
        if name in self._entries:
            raise ConfigError(
                f"{self.kind} {name!r} is already registered ({self._entries[name]!r}); "
                f"registry[{name!r}] = ... replaces it"
            )
        self[name] = entry
        return None

    def get(self, name: str, default: Any = _MISSING) -> T:
        """The entry called `name`, imported if registered by path; for an unknown name,
        `default` where given, else a one-line ConfigError naming the known ones."""
        if isinstance(name, str) and name in self._entries:
            return self[name]
        if default is not _MISSING:
            return default
        raise ConfigError(self.unknown(name))

    def unknown(self, name: object) -> str:
        """The one-line message for a name that is not registered."""
        return f"unknown {self.kind} {name!r}; choose one of {', '.join(self._entries)}"

    def names(self) -> tuple[str, ...]:
        """Every registered name, in registration order (nothing is imported)."""
        return tuple(self._entries)

    def __getitem__(self, name: str) -> T:
        entry = self._entries[name]
        if not isinstance(entry, str):
            return entry
        module, _, attribute = entry.partition(":")
        return getattr(importlib.import_module(module), attribute)

    def __setitem__(self, name: str, entry: T | str) -> None:
        if not isinstance(name, str) or not name.strip():
            raise ConfigError(f"a {self.kind} name must be a non-empty string, got {name!r}")
        if isinstance(entry, str) and not all(entry.partition(":")[::2]):
            raise ConfigError(
                f"{self.kind} {name!r}: expected a 'module:attribute' path, got {entry!r}"
            )
        self._entries[name] = entry

    def __delitem__(self, name: str) -> None:
        del self._entries[name]

    def __contains__(self, name: object) -> bool:  # the mapping's default would import
        return isinstance(name, str) and name in self._entries

    def __iter__(self) -> Iterator[str]:
        return iter(self._entries)

    def __len__(self) -> int:
        return len(self._entries)

    def __repr__(self) -> str:
        return f"Registry({self.kind!r}: {', '.join(self._entries)})"
