import numpy as np
import pytest

from offroad.planning.costs import nav2_to_cost, validate_cost


def test_nav2_conversion_default_unknown_impassable():
    nav = np.array([[0, 126, 252], [253, 254, 255]], dtype=np.uint8)
    c = nav2_to_cost(nav)
    np.testing.assert_allclose(c[0], [0.0, 0.5, 1.0])
    assert np.all(np.isinf(c[1]))


def test_nav2_conversion_options():
    nav = np.array([[253, 255]], dtype=np.uint8)
    c = nav2_to_cost(nav, unknown_cost=0.4, inscribed_is_lethal=False)
    np.testing.assert_allclose(c, [[253 / 252, 0.4]])


def test_nav2_conversion_errors():
    with pytest.raises(ValueError, match="uint8"):
        nav2_to_cost(np.zeros((2, 2), dtype=np.int16))
    with pytest.raises(ValueError, match="2D"):
        nav2_to_cost(np.zeros(4, dtype=np.uint8))
    with pytest.raises(ValueError, match="unknown_cost"):
        nav2_to_cost(np.zeros((2, 2), dtype=np.uint8), unknown_cost=-1.0)


def test_validate_cost_converts_float32_without_changing_values():
    c32 = np.array([[0.25, np.inf]], dtype=np.float32)
    out = validate_cost(c32, name="my_cost")
    assert out.dtype == np.float64 and out.flags.c_contiguous
    np.testing.assert_array_equal(out, [[0.25, np.inf]])
    with pytest.raises(ValueError, match="my_cost contains NaN"):
        validate_cost(np.array([[np.nan]]), name="my_cost")
