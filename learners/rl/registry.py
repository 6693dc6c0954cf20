"""A registry of named classes: the built-in ones register themselves, plug-ins come through entry points.

The learner and adapter registries (``learners.api``, ``learners.adapters``) are each one of these:
classes register under their ``name`` when their module is imported (``register``), other packages
declare theirs in an entry-point group (``name = "pkg.mod:Class"``), loaded on first use and checked
to subclass the registry's base.
"""

from __future__ import annotations

from importlib.metadata import entry_points
from typing import Callable, Generic, TypeVar

__all__ = ["Registry"]

T = TypeVar("T", bound=type)


class Registry(Generic[T]):
    """Classes of one kind (``what``: "learner", "adapter") by name; ``discover`` is called before every
    lookup (it imports the modules whose classes register themselves; it should be cheap once done)."""

    def __init__(self, what: str, base: type, group: str, discover: Callable[[], None] = lambda: None) -> None:
        self.what, self.base, self.group, self.discover = what, base, group, discover
        self._classes: dict[str, T] = {}

    def register(self, cls: T) -> T:
        """Register ``cls`` under ``cls.name`` (a second class under one name is refused)."""
        if not cls.name:
            raise ValueError(f"{cls.__name__}: a {self.what} needs a non-empty name")
        if self._classes.get(cls.name, cls) is not cls:
            raise ValueError(f"a {self.what} named {cls.name!r} is already registered")
        self._classes[cls.name] = cls
        return cls

    def _plugins(self) -> dict[str, Callable[[], T]]:
        return {ep.name: ep.load for ep in entry_points(group=self.group)}

    def names(self) -> list[str]:
        """The built-in names and those that installed packages declare."""
        self.discover()
        return sorted(set(self._classes) | set(self._plugins()))

    def get(self, name: str) -> T:
        """The class registered (or declared by an entry point) as ``name``."""
        self.discover()
        if name in self._classes:
            return self._classes[name]
        plugins = self._plugins()
        if name not in plugins:
            raise ValueError(f"unknown {self.what} {name!r}: expected one of {self.names()}")
        cls = plugins[name]()
        if not (isinstance(cls, type) and issubclass(cls, self.base)):
            raise ValueError(f"entry point {name!r} of group {self.group!r} is not a {self.base.__name__} subclass: {cls!r}")
        return cls
