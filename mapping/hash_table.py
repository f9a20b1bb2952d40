"""Open-addressing hash tables with linear probing, shared by the scan kernels.

A table of ``n_slots`` (a power of two) slots takes a key to slot
``(key * FIBONACCI) & (n_slots - 1)`` and, while that slot holds another key, to the
next one (wrapping around).
"""

from __future__ import annotations

import numpy as np
from numba import njit

#: Fibonacci hashing multiplier: 2**64 divided by the golden ratio (0x9E3779B97F4A7C15),
#: as a signed int64 (the product wraps around). It spreads nearby keys over the table.
FIBONACCI = np.int64(-7046029254386353131)

#: Sentinel of an empty slot in the tables that store row indices (rows are >= 0), and
#: of the end of a chain of rows.
EMPTY = -1


@njit(cache=True, nogil=True, inline="always")
def table_slots(n):
    """Slots for up to ``n`` keys: the least power of two >= ``2 n`` (at most half full,
    so probe runs stay short)."""
    n_slots = 1
    while n_slots < 2 * n:
        n_slots *= 2
    return n_slots


@njit(cache=True, nogil=True, inline="always")
def first_slot(key, n_slots):
    """Home slot of int64 ``key`` in a table of ``n_slots`` (a power of two) slots."""
    return (key * FIBONACCI) & (n_slots - 1)


@njit(cache=True, nogil=True, inline="always")
def next_slot(h, n_slots):
    """The slot probed after slot ``h`` (linear probing, wrapping around)."""
    return (h + 1) & (n_slots - 1)
