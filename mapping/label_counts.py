"""Per-cell label counts stored as uint8: one helper for every map that counts labels.

A count that would pass 255 first halves every count of its cell, so the ratios (and so
the majority label) are kept in ``cells x labels`` bytes.
"""

from __future__ import annotations

from numba import njit

#: The largest uint8 count: the cell's counts are halved before one passes it.
COUNT_MAX = 255


@njit(cache=True, nogil=True, inline="always")
def add_label(counts, k, label):
    """Count one return of ``label`` in cell ``k`` of ``counts`` (``[cells, labels]``
    uint8, modified in place), halving the cell's counts first if it would overflow."""
    if counts[k, label] == COUNT_MAX:
        for c in range(counts.shape[1]):
            counts[k, c] = counts[k, c] >> 1
    counts[k, label] += 1
