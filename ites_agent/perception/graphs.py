"""A few instances of one MediaPipe graph, lent to one caller at a time.

Why: a MediaPipe graph is not re-entrant and runs its model on one core, so a single shared
instance behind a lock made the daemon pool's workers queue for it. Lending each concurrent
caller its own instance (created on demand, at most `size`) lets two workers use two cores;
each instance costs tens of MB and a fraction of a second to load, so they are kept and reused.
"""

from __future__ import annotations

import os
import threading
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from typing import Generic, TypeVar

T = TypeVar("T")


def default_size() -> int:
    """One instance per core the process may use."""
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except (AttributeError, OSError):  # pragma: no cover - not Linux
        return max(1, os.cpu_count() or 1)


class GraphPool(Generic[T]):
    """Instances made by `make`, at most `size`; `lend()` hands out a free one."""

    def __init__(self, make: Callable[[], T], size: int | None = None) -> None:
        self._make = make
        self.size = max(1, int(size or default_size()))
        self._free: list[T] = []
        self._made = 0
        self._cond = threading.Condition()

    @contextmanager
    def lend(self) -> Iterator[T]:
        """A free instance for the duration of the block (made when none is free)."""
        with self._cond:
            while not self._free and self._made >= self.size:
                self._cond.wait()
            if self._free:
                item = self._free.pop()
            else:
                self._made += 1
                item = None
        if item is None:
            try:
                item = self._make()
            except BaseException:
                with self._cond:
                    self._made -= 1
                    self._cond.notify()
                raise
        try:
            yield item
        finally:
            with self._cond:
                self._free.append(item)
                self._cond.notify()

    @property
    def made(self) -> int:
        """How many instances exist."""
        return self._made
