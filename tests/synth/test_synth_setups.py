"""Setups: the Fig. 2 construction and the clumpy cloud's initial conditions."""

import numpy as np
import pytest

from snapcheck.errors import InvalidParameterError
from snapcheck.synth import hydro
from snapcheck.synth.run import h_min_from_ratio
from snapcheck.synth.setups import clumpy_cloud, fig2_central_density, fig2_particles, nH_to_rho, rho_to_nH


@pytest.mark.parametrize("nH", [1e2, 1e3])
def test_fig2_density_is_right_when_h_correct_exceeds_h_min(nH):
    """Fig. 2, left panels: h_correct (eq. 7) > h_min = 15.5 pc, clumped or not the SPH density is right."""
    for clumped in (True, False):
        p = fig2_particles(nH, clumped=clumped, seed=0)
        nH_sph, h = fig2_central_density(p, nH_cm3=nH)
        assert h > 15.5
        assert nH_sph == pytest.approx(nH, rel=0.15)


def test_fig2_clump_below_h_min_is_underestimated_smooth_gas_is_not():
    """Fig. 2, right panels: clumped below h_min -> far too low; smooth -> right (h_correct << h_min)."""
    clumped = fig2_central_density(fig2_particles(1e6, clumped=True, seed=0), nH_cm3=1e6)[0]
    assert clumped < 0.05 * 1e6
    for nH in (1e4, 1e5):    # 1e6 needs 65,000 particles for the smooth medium: above the setup's limit
        smooth = fig2_central_density(fig2_particles(nH, clumped=False, seed=0), nH_cm3=nH)[0]
        assert smooth == pytest.approx(nH, rel=0.05)
    with pytest.raises(InvalidParameterError, match="65,4"):
        fig2_particles(1e6, clumped=False)
    # the underestimate grows with the density contrast below h_min
    series = [fig2_central_density(fig2_particles(n, seed=0), nH_cm3=n)[0] / n for n in (1e4, 1e5, 1e6)]
    assert series[0] > series[1] > series[2]


def test_clumpy_cloud_starts_below_n_H_hmin_with_its_mass_and_at_rest():
    """n_H,clump = 5 < n_H,hmin = 12 cm^-3 (eq. 8, m_B = 1e5 Msun, h_min = 77.5 pc): only Poisson fluctuations start at h_min."""
    p = clumpy_cloud(2000, seed=4)
    assert len(p) == 2000 and p.masses.sum() == pytest.approx(2e8)
    assert np.all(p.velocities == 0)
    np.testing.assert_allclose(p.positions.mean(axis=0), 0, atol=1e-9)
    s = hydro.solve_density(p.positions, p.masses, h_min=h_min_from_ratio(0.25, 200.0))
    assert s.at_h_min.mean() < 0.05     # 3 % for this seed
    assert np.median(rho_to_nH(s.densities)) == pytest.approx(5.0, rel=0.3)
    assert clumpy_cloud(2000, seed=4).positions == pytest.approx(p.positions)   # reproducible


def test_density_conversions_invert_and_match_paper_eq8():
    assert float(rho_to_nH(nH_to_rho(100.0))) == pytest.approx(100.0)
    # eq. (8): n_H,hmin = 5.6 cm^-3 (m_B / 1e5 Msun)(h_min / 100 pc)^-3 with eta = 1.2348
    assert float(rho_to_nH(1e5 * (1.2348 / 100.0) ** 3)) == pytest.approx(5.6, rel=0.02)


def test_setups_refuse_bad_parameters():
    with pytest.raises(InvalidParameterError, match="n_particles"):
        clumpy_cloud(50)
    with pytest.raises(InvalidParameterError, match="nH_clump"):
        clumpy_cloud(1000, nH_clump=0.1, nH_cloud=0.3)
    with pytest.raises(InvalidParameterError):
        fig2_particles(-1.0)
