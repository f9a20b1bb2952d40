"""glibc heap settings for long-running jobs: where large blocks come from, and when the
freed heap goes back to the OS.

glibc serves a ``malloc`` above its mmap threshold with a fresh ``mmap``: every page is
zero-filled and page-faulted in on first touch, and ``free`` unmaps it again. The
threshold adapts to the blocks freed, but never above 32 MiB. A PPO minibatch of
4 x 64 x 64 grids at ``batch_size`` 512 is 33.5 MB once it is float32, and torch
allocates a few such tensors (and their gradients) for every minibatch, so each of them
pays the page faults again: on a 2-core machine that was half of the gradient epochs'
time (``bench/bench_train.py``). :func:`set_mmap_threshold` raises the threshold, so these
blocks are reused from the heap; :func:`release_free_heap` hands the heap's free pages
back, as the env does at each world build.

Elsewhere than glibc (macOS, musl) both are no-ops that return False.
"""

from __future__ import annotations

import contextlib
import ctypes
import ctypes.util
import functools

__all__ = ["release_free_heap", "set_mmap_threshold"]

#: ``mallopt`` parameter numbers (glibc's ``malloc.h``).
_M_TRIM_THRESHOLD = -1
_M_MMAP_THRESHOLD = -3


@functools.cache
def _libc():
    """glibc's ``CDLL``, or None where the C library is not glibc."""
    name = ctypes.util.find_library("c")
    if not name:
        return None
    with contextlib.suppress(OSError):
        lib = ctypes.CDLL(name)
        if hasattr(lib, "mallopt") and hasattr(lib, "malloc_trim"):
            return lib
    return None


def set_mmap_threshold(nbytes: int) -> bool:
    """Serve blocks below ``nbytes`` from the heap, not from a fresh ``mmap`` each.

    Sets glibc's ``M_MMAP_THRESHOLD`` (which also stops its dynamic adjustment) and raises
    ``M_TRIM_THRESHOLD`` to match, so a freed large block stays in the heap for the next
    minibatch instead of being trimmed. Process-wide; call it once, at the start of a job.

    Args:
        nbytes: Threshold, bytes (> 0).

    Returns:
        Whether glibc accepted both settings.
    """
    nbytes = int(nbytes)
    if nbytes <= 0:
        raise ValueError(f"mmap threshold must be > 0 bytes, got {nbytes}")
    lib = _libc()
    if lib is None:
        return False
    ok = lib.mallopt(_M_MMAP_THRESHOLD, ctypes.c_int(min(nbytes, 2**31 - 1)))
    ok_trim = lib.mallopt(_M_TRIM_THRESHOLD, ctypes.c_int(min(2 * nbytes, 2**31 - 1)))
    return bool(ok and ok_trim)


def release_free_heap() -> bool:
    """Hand the heap's free pages back to the OS (glibc's ``malloc_trim(0)``).

    Returns:
        Whether glibc was found (not whether any memory was released).
    """
    lib = _libc()
    if lib is None:
        return False
    lib.malloc_trim(0)
    return True
