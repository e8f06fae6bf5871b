"""One registry shape for every named family of things: planners, tour solvers, map families,
dataset executors, model presets.

A :class:`Registry` maps names to objects (functions, classes, configs).  Entries can be
registered eagerly (:meth:`Registry.register`, :meth:`Registry.add`) or lazily, by the dotted
path of the object (:meth:`Registry.add_lazy`), so that a heavy module is imported only when
its entry is first asked for: ``import sandreg`` stays light.

Example:
    >>> shapes = Registry[int]("shape")
    >>> shapes.add("square", 4)
    >>> shapes.get("square")
    4
    >>> shapes.get("circle")
    Traceback (most recent call last):
    ...
    sandreg.errors.RegistryError: unknown shape 'circle'; choose from: square
"""

from __future__ import annotations

import importlib
from collections.abc import Callable, Iterator
from typing import Generic, TypeVar

from sandreg.errors import RegistryError

T = TypeVar("T")


class Registry(Generic[T]):
    """Named entries of one kind.

    Args:
        kind: what the entries are, for messages ("planner", "tour method", ...).
        sort: list names sorted (default) or in registration order.
    """

    def __init__(self, kind: str, *, sort: bool = True) -> None:
        self.kind = kind
        self.sort = sort
        self._entries: dict[str, T] = {}
        self._lazy: dict[str, str] = {}

    def add(self, name: str, obj: T) -> T:
        """Register ``obj`` under ``name`` (a name may be registered once).

        A lazy entry's own module may register it as it is imported.
        """
        lazy = self._lazy.get(name)
        if lazy is not None and lazy.split(":")[0] == getattr(obj, "__module__", None):
            del self._lazy[name]
        if name in self._entries or name in self._lazy:
            raise ValueError(f"{self.kind} {name!r} is registered twice")
        self._entries[name] = obj
        return obj

    def register(self, name: str) -> Callable[[T], T]:
        """Decorator form of :meth:`add`."""

        def deco(obj: T) -> T:
            return self.add(name, obj)

        return deco

    def add_lazy(self, name: str, target: str) -> None:
        """Register ``"package.module:attribute"``, imported when ``name`` is first asked for."""
        if name in self._entries or name in self._lazy:
            raise ValueError(f"{self.kind} {name!r} is registered twice")
        if ":" not in target:
            raise ValueError(f"lazy target must be 'module:attribute', got {target!r}")
        self._lazy[name] = target

    def get(self, name: str) -> T:
        """The entry ``name``; an unknown name raises :class:`RegistryError` listing the valid."""
        if name in self._entries:
            return self._entries[name]
        if name in self._lazy:
            module, attr = self._lazy[name].split(":")
            obj: T = getattr(importlib.import_module(module), attr)
            # the module may have registered it itself on import; keep one entry either way
            self._lazy.pop(name, None)
            self._entries.setdefault(name, obj)
            return self._entries[name]
        raise RegistryError(f"unknown {self.kind} {name!r}; choose from: {', '.join(self.names())}")

    def names(self) -> list[str]:
        """The registered names (sorted unless the registry keeps registration order)."""
        names = [*self._entries, *(n for n in self._lazy if n not in self._entries)]
        return sorted(names) if self.sort else names

    def __getitem__(self, name: str) -> T:
        return self.get(name)

    def values(self) -> list[T]:
        """The entries, in :meth:`names` order (imports lazy entries)."""
        return [self.get(n) for n in self.names()]

    def __contains__(self, name: object) -> bool:
        return name in self._entries or name in self._lazy

    def __iter__(self) -> Iterator[str]:
        return iter(self.names())

    def __len__(self) -> int:
        return len(self.names())
