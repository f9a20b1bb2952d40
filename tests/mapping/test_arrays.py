import numpy as np
import pytest

from offroad.mapping.arrays import flat_array, read_only_view


def test_read_only_view_shares_memory_and_refuses_writes():
    buf = np.zeros(6, np.float32)
    v = read_only_view(buf, (2, 3))
    assert v.shape == (2, 3) and np.shares_memory(v, buf)
    with pytest.raises(ValueError, match="read-only"):
        v[0, 0] = 1.0
    buf[4] = 2.0  # the owner still writes, and the reader sees it
    assert v[1, 1] == 2.0 and buf.flags.writeable


def test_flat_array_views_where_it_can_and_converts_where_it_must():
    a = np.arange(6, dtype=np.float64).reshape(2, 3)
    flat = flat_array(a, np.float64)
    assert flat.shape == (6,) and np.shares_memory(flat, a) and flat.flags.writeable
    ro = flat_array(a, np.float64, read_only=True)
    assert np.shares_memory(ro, a) and not ro.flags.writeable and a.flags.writeable
    converted = flat_array(a.T, np.float32)  # not C-contiguous, other dtype: a copy
    assert converted.dtype == np.float32 and not np.shares_memory(converted, a)
    assert converted.tolist() == [0.0, 3.0, 1.0, 4.0, 2.0, 5.0]
