"""Say what the first run is doing: numba compiling the kernels, once per install.

The testbed's hot loops are numba kernels with ``cache=True``: the first process after an
install (or a source change) compiles them, later ones load them from the cache. A first
``offroad demo`` therefore spends much of its first minute compiling; this module tells
the user so, with a live count, instead of staying silent. It speaks only when numba
really compiles one of the watched kernels (a cache load is silent), so a warm run says
nothing.
"""

from __future__ import annotations

import importlib
import pkgutil
import threading
import time
from collections.abc import Callable, Iterator
from contextlib import contextmanager

#: Packages whose modules hold numba kernels.
KERNEL_PACKAGES = ("offroad.mapping", "offroad.planning", "offroad.sim")


def kernel_dispatchers(packages: tuple[str, ...] = KERNEL_PACKAGES) -> list:
    """Every cached numba dispatcher defined in ``packages`` (inline-only helpers, which
    are compiled into their callers, left out)."""
    from numba.core.registry import CPUDispatcher

    found = {}
    for name in packages:
        pkg = importlib.import_module(name)
        for info in pkgutil.iter_modules(pkg.__path__, prefix=name + "."):
            module = importlib.import_module(info.name)
            for obj in vars(module).values():
                if (
                    isinstance(obj, CPUDispatcher)
                    and obj.__module__ == info.name
                    and obj.targetoptions.get("inline", "never") == "never"
                    and getattr(obj, "_cache", None) is not None
                ):
                    found[id(obj)] = obj
    return list(found.values())


def is_cached(dispatcher) -> bool:
    """True if numba's on-disk cache holds a compiled version of ``dispatcher`` for its
    current source (False if it would compile, or if that cannot be told)."""
    try:
        return bool(dispatcher._cache._cache_file._load_index())
    except Exception:  # private numba API: treat as "will compile"
        return False


@contextmanager
def compile_report(
    log: Callable[[str], None],
    seconds_per_kernel: float = 0.4,
    interval: float = 5.0,
    packages: tuple[str, ...] = KERNEL_PACKAGES,
    on_first_compile: Callable[[], None] | None = None,
    announce: bool = False,
) -> Iterator[None]:
    """Around a run: when numba starts compiling a watched kernel, say so at once, report
    how many have compiled every ``interval`` seconds, and sum it up at the end.

    Args:
        log: Where the lines go (the CLI passes ``print``).
        seconds_per_kernel: Estimate for the announcement, seconds per kernel not cached
            yet (``bench/bench_compile.py`` measures the real total).
        interval: Seconds between progress lines.
        packages: Packages whose kernels are watched.
        on_first_compile: Called once, when the first watched kernel starts compiling
            (the CLI starts its compile helper there).
        announce: Say it at once, before anything compiles (the caller knows the cache
            is cold); ``on_first_compile`` is then called at once too.
    """
    import numba.core.event as ev

    prefixes = tuple(p + "." for p in packages)
    # busy: seconds with at least one watched compile running (nested compiles of callees
    # and compiles on other threads counted once), not the span from the first to the last
    state = {"t0": None, "count": 0, "depth": 0, "since": 0.0, "busy": 0.0}
    lock = threading.Lock()
    started = threading.Event()
    done = threading.Event()

    def begin() -> None:
        pending = sum(1 for d in kernel_dispatchers(packages) if not is_cached(d))
        log(
            f"compiling numba kernels (first run only: {pending} not cached yet, "
            f"about {pending * seconds_per_kernel:.0f} s on 2 cores; later runs "
            "load them from the cache)"
        )
        if on_first_compile is not None:
            on_first_compile()
        started.set()

    def watched(event) -> bool:
        module = getattr(event.data["dispatcher"].py_func, "__module__", "") or ""
        return module.startswith(prefixes)

    class Listener(ev.Listener):
        def on_start(self, event) -> None:
            if not watched(event):
                return
            with lock:
                now = time.perf_counter()
                first = state["t0"] is None
                if first:
                    state["t0"] = now
                if state["depth"] == 0:
                    state["since"] = now
                state["depth"] += 1
            if first:
                begin()

        def on_end(self, event) -> None:
            if watched(event):
                with lock:
                    state["count"] += 1
                    state["depth"] = max(state["depth"] - 1, 0)
                    if state["depth"] == 0:
                        state["busy"] += time.perf_counter() - state["since"]

    def progress() -> None:
        while not (started.wait(0.5) or done.is_set()):
            pass  # nothing compiles (yet)
        printed_at, printed_count = 0.0, 0
        while not done.wait(0.5):
            with lock:
                now, count = time.perf_counter() - state["t0"], state["count"]
            if now - printed_at >= interval and count != printed_count:
                log(f"  ... {count} kernels compiled, {now:.0f} s")
                printed_at, printed_count = now, count

    if announce:
        state["t0"] = time.perf_counter()
        begin()
    listener = Listener()
    ev.register("numba:compile", listener)
    thread = threading.Thread(target=progress, name="compile-report", daemon=True)
    thread.start()
    try:
        yield
    finally:
        ev.unregister("numba:compile", listener)
        done.set()
        thread.join()
        if state["count"]:
            took = state["busy"]
            log(
                f"compiled {state['count']} kernels in {max(took, 0.5):.0f} s of this run; "
                "they load from the cache next time"
            )
