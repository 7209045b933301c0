"""Live views of a registry: read at each use, so an entry registered later shows everywhere.

The project's registries (controller kinds, ``control.kinds``; the lab's controls,
``controls``) are plain dicts filled at import by ``register`` calls; what other modules
keep are these views, never a copy taken at their own import (a lesson's ``choices``,
the CLI's ``choices``, a dropdown's options read the view when they are used).
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence

__all__ = ["Names", "Attribute"]


class Names(Sequence):
    """The keys of ``entries``, in registration order (``extra`` after them)."""

    def __init__(self, entries: dict, extra: tuple = ()):
        self._entries, self._extra = entries, tuple(extra)

    def __getitem__(self, i):
        return (*self._entries, *self._extra)[i]

    def __len__(self) -> int:
        return len(self._entries) + len(self._extra)

    def __contains__(self, name) -> bool:
        return name in self._entries or name in self._extra

    def __repr__(self) -> str:
        return repr(tuple(self))


class Attribute(Mapping):
    """name -> ``getattr(entry, attribute)`` of every entry (``extra``: fixed pairs after them)."""

    def __init__(self, entries: dict, attribute: str, extra: dict | None = None):
        self._entries, self._attribute, self._extra = entries, attribute, dict(extra or {})

    def __getitem__(self, name):
        if name in self._entries:
            return getattr(self._entries[name], self._attribute)
        return self._extra[name]

    def __iter__(self):
        return iter((*self._entries, *(k for k in self._extra if k not in self._entries)))

    def __len__(self) -> int:
        return len(tuple(iter(self)))
