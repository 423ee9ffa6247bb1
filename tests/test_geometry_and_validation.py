"""Shared argument checks (snapcheck.validation: worker counts, box sides) and periodic geometry (snapcheck.geometry)."""

import numba
import numpy as np
import pytest

from snapcheck.errors import InvalidParameterError
from snapcheck.geometry import minimum_image, wrap_into_box
from snapcheck.validation import box_sides, positive_finite, worker_count


def test_worker_count_accepts_whole_numbers_and_all():
    available = numba.config.NUMBA_NUM_THREADS
    assert worker_count(None) == worker_count(-1) == available
    assert worker_count(1) == 1 and worker_count(2.0) == min(2, available)
    assert worker_count(10**6) == available


@pytest.mark.parametrize("bad", [0, -2, 1.5, True, "2"])
def test_worker_count_rejects(bad):
    with pytest.raises(InvalidParameterError, match="workers"):
        worker_count(bad)


def test_box_sides_and_positive_values():
    np.testing.assert_array_equal(box_sides(5.0), [5.0, 5.0, 5.0])
    np.testing.assert_array_equal(box_sides([1.0, 2.0, 3.0]), [1.0, 2.0, 3.0])
    for bad in ([1.0, 2.0], [1.0, -2.0, 3.0], np.inf):
        with pytest.raises(InvalidParameterError, match="boxsize"):
            box_sides(bad)
    with pytest.raises(InvalidParameterError, match="h"):
        positive_finite([1.0, 0.0], "h")


def test_wrap_into_box_folds_into_the_half_open_box():
    box = np.array([10.0, 20.0, 30.0])
    pos = np.array([[-1.0, 25.0, 30.0], [-1e-17, 0.0, 59.0]])
    out = wrap_into_box(pos, box)
    np.testing.assert_allclose(out, [[9.0, 5.0, 0.0], [0.0, 0.0, 29.0]])
    assert ((out >= 0) & (out < box)).all()
    inside = np.array([[1.0, 2.0, 3.0]])
    assert wrap_into_box(inside, box) is inside


@pytest.mark.parametrize("dx, expect", [(9.0, -1.0), (-9.0, 1.0), (5.0, 5.0), (4.0, 4.0), (-5.0, -5.0)])
def test_minimum_image(dx, expect):
    assert minimum_image(dx, 10.0, True) == expect
    assert minimum_image(dx, 10.0, False) == dx
