"""The jitted kernel shapes and derivatives (numba core) against the vectorised ones in kernels.py."""

import numpy as np
import pytest

from snapcheck.sph import KERNELS, get_kernel
from snapcheck.sph.kernels import jit_kernel_sum as kernel_sum
from snapcheck.sph.kernels import jit_shape as shape
from snapcheck.sph.kernels import jit_shape_and_dq as shape_and_dq

Q = np.concatenate([np.linspace(0.0, 1.2, 1201), [1.0 / 3.0, 0.5, 2.0 / 3.0, 1.0 - 1e-12]])


@pytest.mark.parametrize("name", sorted(KERNELS))
def test_jitted_shape_and_derivative_match_kernels_py(name):
    k = get_kernel(name)
    f = np.array([shape(k.kernel_id, q) for q in Q])
    fd = np.array([shape_and_dq(k.kernel_id, q) for q in Q])
    inside = Q < 1.0
    expect_f = np.where(inside, k.shape(np.minimum(Q, 1.0)), 0.0)
    expect_df = np.where(inside, k.shape_dq(np.minimum(Q, 1.0)), 0.0)
    np.testing.assert_allclose(f, expect_f, rtol=1e-12, atol=1e-14)
    np.testing.assert_allclose(fd[:, 0], expect_f, rtol=1e-12, atol=1e-14)
    np.testing.assert_allclose(fd[:, 1], expect_df, rtol=1e-12, atol=1e-13)


@pytest.mark.parametrize("name", sorted(KERNELS))
def test_jitted_derivative_is_the_derivative_of_the_shape(name):
    k = get_kernel(name)
    q = np.linspace(0.01, 0.99, 99)
    eps = 1e-6
    numeric = np.array([(shape(k.kernel_id, x + eps) - shape(k.kernel_id, x - eps)) / (2 * eps) for x in q])
    analytic = np.array([shape_and_dq(k.kernel_id, x)[1] for x in q])
    np.testing.assert_allclose(analytic, numeric, rtol=1e-6, atol=1e-7)


@pytest.mark.parametrize("name", sorted(KERNELS))
def test_kernel_sum_and_its_log_derivative(name):
    """S(H) = sum_j m_j f(r_j / H) and dS/dln H from the one loop, against finite differences."""
    k = get_kernel(name)
    rng = np.random.default_rng(2)
    r = np.concatenate([[0.0], rng.uniform(0.0, 12.0, 300)])
    m = rng.uniform(0.5, 2.0, r.size)
    H = 10.0
    s, ds = kernel_sum(r.size, r, m, 1.0 / H, k.kernel_id, True)
    assert s == pytest.approx(float(np.sum(m * np.where(r < H, k.shape(np.minimum(r / H, 1.0)), 0.0))), rel=1e-12)
    eps = 1e-6
    up, _ = kernel_sum(r.size, r, m, 1.0 / (H * np.exp(eps)), k.kernel_id, True)
    down, _ = kernel_sum(r.size, r, m, 1.0 / (H * np.exp(-eps)), k.kernel_id, True)
    assert ds == pytest.approx((up - down) / (2 * eps), rel=1e-5)
    count, _ = kernel_sum(r.size, r, m, 1.0 / H, k.kernel_id, False)
    assert count == pytest.approx(float(np.sum(np.where(r < H, k.shape(np.minimum(r / H, 1.0)), 0.0))), rel=1e-12)
