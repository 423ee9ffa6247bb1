"""Direct-sum softened gravity: against brute force, the paper's force laws, and momentum conservation."""

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from snapcheck.errors import InvalidParameterError
from snapcheck.synth import gravity
from snapcheck.units import G_INTERNAL


def _brute_force(pos, mass, eps, kernel):
    d = pos[None, :, :] - pos[:, None, :]          # x_j - x_i
    r = np.linalg.norm(d, axis=2)
    np.fill_diagonal(r, 1.0)
    a_mag = gravity.point_mass_acceleration(r, 1.0, eps, kernel) / np.maximum(r, 1e-300)
    np.fill_diagonal(a_mag, 0.0)
    return np.einsum("ij,ijk,j->ik", a_mag, d, mass)


@pytest.mark.parametrize("kernel", ["plummer", "wendland_c2"])
def test_accelerations_match_brute_force_pairwise_sum(kernel):
    rng = np.random.default_rng(3)
    pos = rng.normal(0, 300.0, (300, 3))
    mass = rng.uniform(1e4, 1e6, 300)
    a = gravity.accelerations(pos, mass, 50.0, kernel)
    ref = _brute_force(pos, mass, 50.0, kernel)
    np.testing.assert_allclose(a, ref, rtol=1e-10, atol=1e-12 * np.abs(ref).max())


def test_wendland_force_is_newtonian_beyond_three_eps_and_continuous_at_H():
    """Ploeckinger et al. (2023), eq. A25: |a| = G M r V(u) / H^3 for u < 1, V(1) = 1."""
    eps, M = 100.0, 1e7
    H = 3 * eps
    inside = gravity.point_mass_acceleration(H * (1 - 1e-9), M, eps, "wendland_c2")
    assert inside == pytest.approx(G_INTERNAL * M / H**2, rel=1e-7)
    pos = np.array([[0.0, 0, 0], [0.0, 0, 0]])
    for r in (0.5 * H, 0.99 * H, 1.01 * H, 3 * H):
        pos[1, 0] = r
        a = gravity.accelerations(pos, np.array([M, 0.0]), eps, "wendland_c2")
        expected = gravity.point_mass_acceleration(r, M, eps, "wendland_c2")
        assert -a[1, 0] == pytest.approx(expected, rel=1e-12)
    # harmonic core: |a| -> 14 G M r / H^3 for r << H
    assert gravity.point_mass_acceleration(1e-3 * H, M, eps, "wendland_c2") == pytest.approx(
        14 * G_INTERNAL * M * 1e-3 * H / H**3, rel=1e-5)


@pytest.mark.slow
@pytest.mark.parametrize("kernel", ["plummer", "wendland_c2"])
def test_force_is_minus_gradient_of_potential_energy(kernel):
    rng = np.random.default_rng(5)
    pos = rng.normal(0, 200.0, (40, 3))
    mass = rng.uniform(1e5, 2e5, 40)
    a = gravity.accelerations(pos, mass, 80.0, kernel)
    step = 1e-3
    for i in (0, 7, 23):
        for d in range(3):
            plus, minus = pos.copy(), pos.copy()
            plus[i, d] += step
            minus[i, d] -= step
            dE = gravity.potential_energy(plus, mass, 80.0, kernel) - gravity.potential_energy(minus, mass, 80.0, kernel)
            assert -dE / (2 * step) / mass[i] == pytest.approx(a[i, d], rel=1e-5, abs=1e-9 * np.abs(a).max())


@settings(max_examples=25, deadline=None)
@given(n=st.integers(2, 60), seed=st.integers(0, 2**31 - 1), eps=st.floats(0.1, 1e3),
       kernel=st.sampled_from(["plummer", "wendland_c2"]))
def test_total_gravitational_force_vanishes_to_round_off(n, seed, eps, kernel):
    rng = np.random.default_rng(seed)
    pos = rng.normal(0, 500.0, (n, 3))
    mass = rng.uniform(1e3, 1e7, n)
    f = mass[:, None] * gravity.accelerations(pos, mass, eps, kernel)
    scale = np.abs(f).sum(axis=0).max()
    assert np.all(np.abs(f.sum(axis=0)) <= 1e-13 * scale)


def test_unknown_softening_kernel_and_bad_shapes_are_refused():
    with pytest.raises(InvalidParameterError, match="softening kernel"):
        gravity.accelerations(np.zeros((2, 3)), np.ones(2), 1.0, "spline")
    with pytest.raises(InvalidParameterError, match=r"shape \(N, 3\)"):
        gravity.accelerations(np.zeros((2, 2)), np.ones(2), 1.0)
    with pytest.raises(InvalidParameterError, match="softening"):
        gravity.accelerations(np.zeros((2, 3)), np.ones(2), 0.0)
