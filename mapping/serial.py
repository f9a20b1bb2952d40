"""One thread at a time per object: for stateful algorithms that keep work buffers.

Planners and the mapper keep work arrays (and, for the incremental ones, their search
state) between calls. Used from several threads at once without care they would
silently mix one call's buffers into another's. Methods marked :func:`serialized` hold
a per-instance re-entrant lock instead, so a shared instance is safe and calls from
several threads simply take turns.

State that carries from one query to the next (an incremental search, a random number
generator) would still make a thread's answers depend on what the other threads asked
in between. :meth:`Serialized.per_thread` keeps such state once per thread, so each
thread of a shared instance gets the answers it would get from an instance of its own.

The lock costs about 0.3 us per call on this project's 2-core reference machine, against
about 100 us for an A* query on a 20 x 20 grid. For parallel speed, give each thread its
own instance.
"""

from __future__ import annotations

import copy
import functools
import threading
from collections.abc import Callable
from typing import Any, TypeVar

F = TypeVar("F", bound=Callable[..., Any])
T = TypeVar("T")

_LOCK = "_serial_lock"
_LOCAL = "_serial_local"  # threading.local holding each thread's state
_CARRIED = "_serial_carried"  # the state a copy or unpickled instance starts each thread from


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
    """``state`` (an instance's ``__dict__``) without its lock and per-thread store, for
    ``__getstate__``."""
    if _LOCK in state or _LOCAL in state:
        state = {k: v for k, v in state.items() if k not in (_LOCK, _LOCAL)}
    return state


class Serialized:
    """Base for classes with :func:`serialized` methods and per-thread state.

    Copies and pickles drop the lock (each copy makes its own). They carry the copying
    thread's :meth:`per_thread` state, and every thread of the copy starts from (a copy
    of) it, so a copy answers the next query as the original would have.
    """

    def per_thread(self, make: Callable[[], T]) -> T:
        """The calling thread's state, made by ``make()`` on the thread's first use.

        The state lives as long as the thread (or until :meth:`reset_per_thread`).
        """
        local = self.__dict__.get(_LOCAL)
        if local is None:
            local = self.__dict__.setdefault(_LOCAL, threading.local())
        try:
            return local.state
        except AttributeError:
            carried = self.__dict__.get(_CARRIED)
            local.state = make() if carried is None else copy.deepcopy(carried)
            return local.state

    def reset_per_thread(self) -> None:
        """Forget every thread's state: each thread's next use makes it anew."""
        self.__dict__[_LOCAL] = threading.local()
        self.__dict__.pop(_CARRIED, None)

    def __getstate__(self) -> dict:
        state = drop_lock(self.__dict__)
        local = self.__dict__.get(_LOCAL)
        if local is not None and hasattr(local, "state"):
            state = {**state, _CARRIED: local.state}
        return state
