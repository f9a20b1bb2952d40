"""Say what the first run is doing: numba compiling the kernels, once per install.

The testbed's hot loops are numba kernels with ``cache=True``: the first process after an
install (or a source change) compiles them, later ones load them from the cache. A first
``offroad demo`` therefore spends most of its first minute compiling; this module tells
the user so, with a live count, instead of staying silent.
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
    seconds_per_kernel: float = 0.9,
    interval: float = 5.0,
    packages: tuple[str, ...] = KERNEL_PACKAGES,
) -> Iterator[None]:
    """Around a first run: if kernels are not in the cache yet, say so at once, report
    how many have compiled every ``interval`` seconds, and sum it up at the end.

    Args:
        log: Where the lines go (the CLI passes ``print``).
        seconds_per_kernel: Estimate for the announcement, seconds per kernel
            (``bench/bench_numba_cache.py`` measures the real total).
        interval: Seconds between progress lines.
        packages: Packages whose kernels are watched.
    """
    pending = [d for d in kernel_dispatchers(packages) if not is_cached(d)]
    if not pending:
        yield
        return
    estimate = len(pending) * seconds_per_kernel
    log(
        f"compiling numba kernels ({len(pending)} not cached yet; first run only, "
        f"about {estimate:.0f} s on 2 cores; later runs load them from the cache)"
    )
    done = threading.Event()
    t0 = time.perf_counter()
    last = {"count": 0, "t": 0.0}

    def compiled() -> int:
        return sum(1 for d in pending if d.signatures)

    def ticker() -> None:
        printed_at, printed_count = 0.0, 0
        while not done.wait(0.5):
            now, count = time.perf_counter() - t0, compiled()
            if count != last["count"]:
                last["count"], last["t"] = count, now
            if now - printed_at >= interval and count != printed_count:
                log(f"  ... {count} of {len(pending)} kernels compiled, {now:.0f} s")
                printed_at, printed_count = now, count

    thread = threading.Thread(target=ticker, name="compile-report", daemon=True)
    thread.start()
    try:
        yield
    finally:
        done.set()
        thread.join()
        count = compiled()
        if count:
            log(
                f"compiled {count} kernels in the first {max(last['t'], 0.5):.0f} s of this run; "
                "they load from the cache next time"
            )
