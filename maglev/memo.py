"""The one memo of the project: a bounded, least-recently-used map from a key to a value made once.

Used where a result depends on its key alone and costs far more than a look-up: a design report by
its configuration (tens of ms, an LMI design hundreds), a worksheet's reference run, an LMI
problem built once per shape (cvxpy's parametrized problems: built in ~1 s, solved in ~0.1 s); and, with
``put``/``peek``, as a bounded table of what a service last saw (the answers' store: names, counts).
``functools.lru_cache`` does the same for functions of hashable arguments; this one takes the key
the caller computes (a configuration's JSON) and can be cleared or sized per use.
"""
from __future__ import annotations

import threading
from collections import OrderedDict
from typing import Callable, Generic, Hashable, TypeVar

V = TypeVar("V")


class Memo(Generic[V]):
    """``get(key, make)``: the value kept for ``key``, else ``make()``'s, kept; at most ``size`` kept,
    the least recently used dropped first. Thread-safe; ``make`` runs outside the lock (two threads
    asking for the same new key may both make it: the value must depend on the key alone)."""

    def __init__(self, size: int):
        if size < 1:
            raise ValueError("Memo size must be >= 1")
        self.size = size
        self._items: OrderedDict[Hashable, V] = OrderedDict()
        self._lock = threading.Lock()

    def get(self, key: Hashable, make: Callable[[], V]) -> V:
        with self._lock:
            if key in self._items:
                self._items.move_to_end(key)
                return self._items[key]
        value = make()
        with self._lock:
            self._items[key] = value
            self._items.move_to_end(key)
            while len(self._items) > self.size:
                self._items.popitem(last=False)
        return value

    def put(self, key: Hashable, value: V) -> None:
        """Keep ``value`` for ``key`` (replacing what was kept), as the most recently used."""
        with self._lock:
            self._items[key] = value
            self._items.move_to_end(key)
            while len(self._items) > self.size:
                self._items.popitem(last=False)

    def peek(self, key: Hashable, default=None):
        """The value kept for ``key``, else ``default``; the order of use is left as it is."""
        with self._lock:
            return self._items.get(key, default)

    def __contains__(self, key: Hashable) -> bool:
        with self._lock:
            return key in self._items

    def __len__(self) -> int:
        with self._lock:
            return len(self._items)

    def clear(self) -> None:
        with self._lock:
            self._items.clear()


__all__ = ["Memo"]
