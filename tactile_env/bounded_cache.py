"""A small thread-safe mapping of bounded size that forgets its least recently used entry first.

The package's per-process caches (the finger's ray-cast surfaces, the benchmark scans in memory,
the reconstruction's base states) all keep results that can be recomputed; this bounds the
memory they take. Several envs may share a process, in threads too, so every operation holds a
lock; a value computed twice by two threads at once is stored once, the later one winning.
"""

from __future__ import annotations

import threading
from collections import OrderedDict
from collections.abc import Hashable
from typing import Generic, TypeVar

from tactile_env.validation import check_integer

KeyT = TypeVar("KeyT", bound=Hashable)
ValueT = TypeVar("ValueT")


class BoundedCache(Generic[KeyT, ValueT]):
    """A mapping of at most ``max_entries`` entries; storing past the bound drops the least recently used.

    A :meth:`get` that finds its key and a :meth:`put` count as uses.

    Args:
        max_entries: the most entries kept, an integer >= 1.

    Attributes:
        max_entries: as given.
    """

    def __init__(self, max_entries: int) -> None:
        self.max_entries = check_integer("max_entries", max_entries, 1)
        self._entries: OrderedDict[KeyT, ValueT] = OrderedDict()  # least recently used first
        self._lock = threading.Lock()

    def get(self, key: KeyT) -> ValueT | None:
        """The value stored under ``key`` (now the most recently used), or None."""
        with self._lock:
            value = self._entries.get(key)
            if value is not None:
                self._entries.move_to_end(key)
            return value

    def put(self, key: KeyT, value: ValueT) -> None:
        """Store ``value`` under ``key`` as the most recently used, then drop entries past the bound.

        Args:
            key: the entry's key.
            value: the value to keep.
        """
        with self._lock:
            self._entries[key] = value
            self._entries.move_to_end(key)
            while len(self._entries) > self.max_entries:
                self._entries.popitem(last=False)

    def keys(self) -> list[KeyT]:
        """The keys, least recently used first."""
        with self._lock:
            return list(self._entries)

    def clear(self) -> None:
        """Forget every entry."""
        with self._lock:
            self._entries.clear()

    def __len__(self) -> int:
        with self._lock:
            return len(self._entries)
