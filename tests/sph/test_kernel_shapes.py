"""snapcheck.sph.kernels: normalisation by quadrature, shape, gamma_k and h conventions."""

import numpy as np
import pytest
from scipy.integrate import quad

from snapcheck.errors import InvalidParameterError
from snapcheck.sph.kernels import KERNELS, STORED_H_CONVENTION, get_kernel, support_from_stored

ALL = sorted(KERNELS)


@pytest.mark.parametrize("name", ALL)
def test_kernel_integrates_to_one_over_its_support(name):
    k = KERNELS[name]
    H = 2.7
    value, _ = quad(lambda r: 4 * np.pi * r**2 * float(k.w(r, H)), 0, H, points=[H / 3, H / 2, 2 * H / 3])
    assert value == pytest.approx(1.0, abs=1e-10)


@pytest.mark.parametrize("name", ALL)
def test_kernel_is_non_negative_decreasing_and_zero_outside(name):
    k = KERNELS[name]
    q = np.linspace(0, 1.5, 3001)
    w = k.w(q, 1.0)
    assert np.all(w >= 0)
    assert np.all(np.diff(w) <= 1e-12)
    assert np.all(w[q >= 1] == 0)


@pytest.mark.parametrize("name", ALL)
def test_kernel_derivative_matches_finite_difference(name):
    k = KERNELS[name]
    r = np.linspace(0.01, 0.99, 97)
    eps = 1e-6
    numeric = (k.w(r + eps, 1.0) - k.w(r - eps, 1.0)) / (2 * eps)
    np.testing.assert_allclose(k.dw_dr(r, 1.0), numeric, rtol=1e-5, atol=1e-7)


@pytest.mark.parametrize("name", ALL)
def test_gamma_k_is_support_over_twice_the_standard_deviation(name):
    # Dehnen & Aly (2012): h = 2 sigma with sigma^2 = (1/3) int r^2 W d^3r, so H / h = gamma_k.
    k = KERNELS[name]
    second_moment, _ = quad(lambda r: 4 * np.pi * r**4 * float(k.w(r, 1.0)), 0, 1, points=[1 / 3, 0.5, 2 / 3])
    h = 2 * np.sqrt(second_moment / 3)
    assert 1 / h == pytest.approx(k.gamma_k, rel=2e-6)


def test_names_are_forgiving_and_unknown_ones_list_the_known():
    assert get_kernel("Wendland C2").name == "wendland_c2"
    assert get_kernel("cubic spline").name == "cubic_spline"
    with pytest.raises(InvalidParameterError, match="wendland_c2"):
        get_kernel("gaussian")


def test_swift_stores_h_and_gadget_stores_the_support():
    assert support_from_stored(1.0, "SWIFT", "wendland_c2") == pytest.approx(1.936492)
    assert support_from_stored(1.0, "Gadget-4", "cubic_spline") == pytest.approx(1.0)
    assert set(STORED_H_CONVENTION.values()) == {"h", "support"}
