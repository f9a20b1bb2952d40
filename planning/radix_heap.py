"""Radix heap for monotone priority queues (numba), keyed on float64 bit patterns.

Ahuja, Mehlhorn, Orlin & Tarjan, "Faster algorithms for the shortest path problem" (1990).
A search with a consistent heuristic pops keys that never decrease, so an entry is filed in
bucket ``b = bit length of (key XOR last)`` relative to the last popped key ``last``: bucket 0
holds keys equal to ``last``, and every key in bucket ``b`` is smaller than every key in a
higher bucket. A pop takes from bucket 0; when it is empty, the lowest non-empty bucket is
scanned for its minimum, which becomes ``last``, and its entries are refiled into lower
buckets. For non-negative floats the IEEE-754 bit pattern read as an integer orders like the
value, so the key is ``f``'s bits, exact (no quantisation).

Storage is a pool of entries (``key`` int64, ``node`` int32, ``nxt`` int32 links) with a free
list and one singly linked list per bucket (``head``, 65 entries, -1 when empty); the scalar
state ``(mask, free, top, last)`` is passed in and returned, ``mask`` bit ``b - 1`` set when
bucket ``b >= 1`` is non-empty. Entries equal to ``last`` pop last in, first out. A pop
frees the entries of nodes the search has closed as it meets them while refiling.
"""

from __future__ import annotations

import numpy as np
from llvmlite import ir
from numba import njit, types
from numba.extending import intrinsic


@intrinsic
def _ctlz(typingctx, x):
    """Leading zero bits of an int64 (64 for zero)."""
    sig = types.int64(types.int64)

    def codegen(context, builder, signature, args):
        return builder.ctlz(args[0], ir.Constant(ir.IntType(1), 0))

    return sig, codegen


@intrinsic
def _cttz(typingctx, x):
    """Trailing zero bits of an int64 (64 for zero)."""
    sig = types.int64(types.int64)

    def codegen(context, builder, signature, args):
        return builder.cttz(args[0], ir.Constant(ir.IntType(1), 0))

    return sig, codegen


@intrinsic
def float_bits(typingctx, x):
    """IEEE-754 bit pattern of a float64 as an int64 (orders like the value for x >= 0)."""
    sig = types.int64(types.float64)

    def codegen(context, builder, signature, args):
        return builder.bitcast(args[0], ir.IntType(64))

    return sig, codegen


@intrinsic
def bits_float(typingctx, x):
    """The float64 whose IEEE-754 bit pattern is the int64 ``x`` (inverse of ``float_bits``)."""
    sig = types.float64(types.int64)

    def codegen(context, builder, signature, args):
        return builder.bitcast(args[0], ir.DoubleType())

    return sig, codegen


@njit(error_model="numpy", cache=True)
def rh_push(key, node, nxt, head, mask, free, top, last, k, v):
    """File node ``v`` under key ``k >= last``; returns ``(mask, free, top)``.

    The caller checks ``top < key.size`` (no free entry and a full pool overflows).
    """
    if free >= 0:
        e = free
        free = nxt[e]
    else:
        e = top
        top += 1
    key[e] = k
    node[e] = v
    b = 64 - _ctlz(k ^ last)
    nxt[e] = head[b]
    head[b] = e
    if b > 0:
        mask |= np.int64(1) << (b - 1)
    return mask, free, top


@njit(error_model="numpy", cache=True)
def rh_pop(key, node, nxt, head, mask, free, last, flags, closed):
    """Remove an entry with the smallest key whose node is still open.

    For a search that closes nodes: entries whose node has the ``closed`` bit set in
    ``flags`` (superseded by a cheaper entry already popped) are freed while their bucket
    is refiled instead of being carried down to bucket 0.

    Returns ``(node, mask, free, last)``, node -1 when no open entry is left. Entries in
    bucket 0 may still be closed: the caller keeps its own check.
    """
    while head[0] < 0:
        if mask == 0:
            return -1, mask, free, last
        i = _cttz(mask) + 1
        e = head[i]
        head[i] = -1
        mask &= ~(np.int64(1) << (i - 1))
        # one pass: free the closed entries, chain the open ones and find their minimum
        mn = np.int64(0x7FFFFFFFFFFFFFFF)
        chain = -1
        while e >= 0:
            x = nxt[e]
            if flags[node[e]] & closed:
                nxt[e] = free
                free = e
            else:
                mn = min(mn, key[e])
                nxt[e] = chain
                chain = e
            e = x
        if chain < 0:
            continue
        last = mn
        e = chain
        while e >= 0:
            x = nxt[e]
            b = 64 - _ctlz(key[e] ^ last)
            nxt[e] = head[b]
            head[b] = e
            if b > 0:
                mask |= np.int64(1) << (b - 1)
            e = x
    e = head[0]
    head[0] = nxt[e]
    v = node[e]
    nxt[e] = free
    free = e
    return v, mask, free, last
