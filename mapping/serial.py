"""One thread at a time per object: for stateful algorithms that keep work buffers.

Planners and the mapper keep work arrays (and, for the incremental ones, their search
state) between calls. Used from several threads at once without care they would
silently mix one call's buffers into another's. Methods marked :func:`serialized` hold
a per-instance re-entrant lock instead, so a shared instance is safe and calls from
several threads simply take turns. The lock costs about 0.3 us per call on this
project's 2-core reference machine, against about 100 us for an A* query on a 20 x 20
grid. For parallel speed, give each thread its own instance.
"""

from __future__ import annotations

import functools
import threading
from collections.abc import Callable
from typing import Any, TypeVar

F = TypeVar("F", bound=Callable[..., Any])

_LOCK = "_serial_lock"


def serialized(method: F) -> F:
    """Run ``method`` under its instance's lock (made on first use, never pickled)."""

    @functools.wraps(method)
    def locked(self, *args, **kwargs):
        lock = self.__dict__.get(_LOCK)
        if lock is None:
            # dict.setdefault is atomic: two first callers end up with the same lock
            lock = self.__dict__.setdefault(_LOCK, threading.RLock())
        with lock:
            return method(self, *args, **kwargs)

    return locked  # type: ignore[return-value]


def drop_lock(state: dict) -> dict:
    """``state`` (an instance's ``__dict__``) without its lock, for ``__getstate__``."""
    if _LOCK in state:
        state = dict(state)
        del state[_LOCK]
    return state


class Serialized:
    """Base for classes with :func:`serialized` methods: copies and pickles drop the
    lock (each copy makes its own)."""

    def __getstate__(self) -> dict:
        return drop_lock(self.__dict__)
