"""SPH of the built-in integrator: the h-rho solve, the h_min clamp, momentum-conserving forces."""

import numpy as np
import pytest
import unyt
from hypothesis import given, settings
from hypothesis import strategies as st

from snapcheck.sph.kernels import get_kernel
from snapcheck.synth import hydro


def _cloud(n=800, seed=2):
    rng = np.random.default_rng(seed)
    pos = np.vstack([rng.normal(0, 30.0, (n // 2, 3)), rng.uniform(-300, 300, (n - n // 2, 3))])
    return pos, np.full(n, 1e5)


def test_solution_meets_swift_neighbour_condition_and_matches_brute_force_density():
    """h^3 sum_j W(r_ij, h) = eta^3, i.e. norm sum_j f(r_ij / H) = (gamma_k eta)^3 (SWIFT)."""
    pos, m = _cloud()
    s = hydro.solve_density(pos, m, eta=1.2348)
    k = get_kernel("wendland_c2")
    r = np.linalg.norm(pos[:, None] - pos[None], axis=2)
    count = k.norm * k.shape(r / s.supports[:, None]).sum(axis=1)
    np.testing.assert_allclose(count, (k.gamma_k * 1.2348) ** 3, rtol=1e-5)
    rho = (m[None] * k.w(r, s.supports[:, None])).sum(axis=1)
    np.testing.assert_allclose(s.densities, rho, rtol=1e-12)
    np.testing.assert_allclose(s.smoothing_lengths * k.gamma_k, s.supports)


def test_h_min_clamp_fixes_h_and_sums_with_h_min():
    pos, m = _cloud()
    free = hydro.solve_density(pos, m)
    h_min = float(np.percentile(free.smoothing_lengths, 60))
    s = hydro.solve_density(pos, m, h_min=h_min, h_guess=free.smoothing_lengths)
    below = free.smoothing_lengths < h_min
    assert below.sum() > 100
    np.testing.assert_array_equal(s.at_h_min, below)
    np.testing.assert_allclose(s.smoothing_lengths[below], h_min)
    np.testing.assert_allclose(s.smoothing_lengths[~below], free.smoothing_lengths[~below], rtol=1e-6)
    # the clamped kernel averages over a larger volume: the dense core is underestimated
    assert np.mean(s.densities[below] < free.densities[below]) > 0.8
    np.testing.assert_array_equal(s.omegas[below], 1.0)


@pytest.mark.parametrize("h_min", [0.0, 20.0])
def test_density_agrees_with_snapcheck_sph_density(h_min):
    """The integrator solves the same h-rho condition with the same clamp as snapcheck.sph."""
    from snapcheck import sph
    pos, m = _cloud()
    ours = hydro.solve_density(pos, m, h_min=h_min)
    theirs = sph.density(pos * unyt.pc, m * unyt.Msun, h_min=h_min * unyt.pc, tolerance=1e-6)
    np.testing.assert_allclose(ours.densities, theirs.densities.to_value("Msun/pc**3"), rtol=1e-4)
    np.testing.assert_allclose(ours.smoothing_lengths, theirs.smoothing_lengths.to_value("pc"), rtol=1e-4)


@settings(max_examples=15, deadline=None)
@given(seed=st.integers(0, 2**31 - 1), n=st.integers(20, 300), alpha=st.sampled_from([0.0, 1.0]),
       h_min=st.sampled_from([0.0, 30.0]))
def test_hydro_forces_conserve_momentum_to_round_off(seed, n, alpha, h_min):
    rng = np.random.default_rng(seed)
    pos = rng.normal(0, 100.0, (n, 3))
    vel = rng.normal(0, 5.0, (n, 3))
    m = np.full(n, 1e5)
    s = hydro.solve_density(pos, m, h_min=h_min)
    acc, vsig = hydro.hydro_accelerations(pos, vel, m, s, hydro.EquationOfState(1.0, rho_c=0.5), alpha=alpha)
    f = m[:, None] * acc
    assert np.all(np.abs(f.sum(axis=0)) <= 1e-12 * np.abs(f).sum(axis=0).max())
    assert np.all(vsig >= 2.0 - 1e-12)   # at least 2 c_s


def test_pressure_pushes_a_compressed_blob_outwards():
    rng = np.random.default_rng(4)
    pos = rng.normal(0, 50.0, (500, 3))
    m = np.full(500, 1e5)
    s = hydro.solve_density(pos, m)
    acc, _ = hydro.hydro_accelerations(pos, np.zeros_like(pos), m, s, hydro.EquationOfState(1.0))
    outer = np.linalg.norm(pos, axis=1) > 60
    radial = np.einsum("ij,ij->i", acc[outer], pos[outer])
    assert np.mean(radial > 0) > 0.9
