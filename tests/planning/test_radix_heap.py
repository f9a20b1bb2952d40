"""The radix heap against heapq, in the monotone, lazily deleting use the searches make."""

import heapq

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st
from numba import njit

from offroad.planning.radix_heap import bits_float, float_bits, rh_pop, rh_push

CLOSED = 2


@njit
def to_bits(x):
    return float_bits(x)


@njit
def from_bits(b):
    return bits_float(b)


def run_radix(ops, n_nodes):
    """Replay ``ops`` on the radix heap; returns the keys of the pops a search accepts."""
    cap = len(ops) + 8
    key = np.empty(cap, np.int64)
    node = np.empty(cap, np.int32)
    nxt = np.empty(cap, np.int32)
    head = np.full(65, -1, np.int32)
    flags = np.zeros(n_nodes, np.uint8)
    mask, free, top, last = np.int64(0), -1, 0, np.int64(0)
    accepted = []
    for op, v, k in ops:
        if op == "push":
            mask, free, top = rh_push(key, node, nxt, head, mask, free, top, last, to_bits(k), v)
            continue
        while True:
            u, mask, free, last = rh_pop(key, node, nxt, head, mask, free, last, flags, CLOSED)
            if u < 0 or not flags[u] & CLOSED:
                break  # empty, or an open node (closed ones are skipped, as the searches do)
        if u >= 0:
            flags[u] |= CLOSED
            accepted.append(from_bits(last))
    return accepted


def run_heapq(ops, n_nodes):
    heap, closed, accepted = [], np.zeros(n_nodes, bool), []
    for op, v, k in ops:
        if op == "push":
            heapq.heappush(heap, (k, v))
            continue
        while heap and closed[heap[0][1]]:
            heapq.heappop(heap)
        if heap:
            k, u = heapq.heappop(heap)
            closed[u] = True
            accepted.append(k)
    return accepted


@settings(max_examples=150, deadline=None)
@given(seed=st.integers(0, 2**31 - 1), n=st.integers(1, 300))
def test_pops_match_heapq_with_ties_and_superseded_entries(seed, n):
    rng = np.random.default_rng(seed)
    ops, last, n_nodes, open_key = [], 0.0, 0, {}
    for _ in range(n):
        r = rng.random()
        if r < 0.55 or not open_key:  # a new node, at the last key or above it (ties too)
            k = last + (0.0 if rng.random() < 0.3 else float(rng.exponential(2.0)))
            ops.append(("push", n_nodes, k))
            open_key[n_nodes] = k
            n_nodes += 1
        elif r < 0.75:  # a cheaper entry for a queued node: its old one goes stale
            v = int(rng.choice(list(open_key)))
            k = last + (open_key[v] - last) * float(rng.random())
            ops.append(("push", v, k))
            open_key[v] = k
        else:
            ops.append(("pop", -1, 0.0))
            if open_key:  # the reference pop tells the next key floor and the node closed
                v = min(open_key, key=lambda u: (open_key[u], u))
                last = open_key.pop(v)
    ops += [("pop", -1, 0.0)] * (n_nodes + 1)
    got = run_radix(ops, n_nodes)
    want = run_heapq(ops, n_nodes)
    assert got == want
    assert all(a <= b for a, b in zip(got, got[1:], strict=False))
