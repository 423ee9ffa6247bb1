"""The density solve on distributions whose density is known (lattice, glass, the paper's Fig. 2)."""

import numpy as np
import pytest
import unyt
from scipy.spatial import cKDTree

from snapcheck.sph import density, get_kernel
from snapcheck.units import nH_to_density


def _lattice(n_side, spacing):
    g = (np.arange(n_side) + 0.5) * spacing
    return np.stack(np.meshgrid(g, g, g, indexing="ij"), -1).reshape(-1, 3)


def _glass(n_side, box, seed=0, steps=30):
    """Glass-like positions: random points pushed apart by a short-range repulsion until settled."""
    rng = np.random.default_rng(seed)
    a = box / n_side
    x = rng.uniform(0.0, box, (n_side**3, 3))
    for _ in range(steps):
        _, idx = cKDTree(x, boxsize=box).query(x, k=13)
        dx = x[:, None, :] - x[idx[:, 1:]]
        dx -= box * np.round(dx / box)
        r = np.linalg.norm(dx, axis=2)[..., None]
        x = (x + 0.2 * a * (dx / r * np.clip(1.5 * a - r, 0.0, None) / a).sum(axis=1)) % box
    return x


@pytest.mark.parametrize(("kernel", "definition", "n_ngb", "max_error"), [
    ("cubic_spline", "gadget", 64, 0.002),     # measured -0.11 %
    ("quintic_spline", "swift", None, 0.001),   # measured -0.01 %
    ("wendland_c2", "swift", 200, 0.002),       # measured +0.13 %
    ("wendland_c6", "swift", None, 0.005),      # measured +0.33 %
])
def test_lattice_density_is_analytic_to_below_one_percent(kernel, definition, n_ngb, max_error):
    pos = _lattice(14, 10.0) * unyt.pc
    d = density(pos, 1e4 * unyt.Msun, boxsize=140 * unyt.pc, kernel=kernel, definition=definition, n_ngb=n_ngb)
    rho = d.densities.to_value("Msun/pc**3")
    assert d.converged.all()
    assert np.ptp(rho) / 10.0 < 1e-6            # every lattice site is equivalent
    assert abs(np.median(rho) / 10.0 - 1.0) < max_error


def test_lattice_density_with_swift_default_shows_wendland_c2_bias():
    """Wendland C2 at 57 neighbours overestimates by ~2 % (Dehnen & Aly 2012, sec. 2.5): SWIFT's h."""
    d = density(_lattice(14, 10.0) * unyt.pc, 1e4 * unyt.Msun, boxsize=140 * unyt.pc)
    bias = np.median(d.densities.to_value("Msun/pc**3")) / 10.0 - 1.0
    assert bias == pytest.approx(0.0184, abs=0.0005)
    # the defining relation holds exactly: h = eta (m / rho)^(1/3) for equal masses (eq. 7)
    h = d.smoothing_lengths.to_value("pc")
    np.testing.assert_allclose(h, 1.2348 * (1e4 / d.densities.to_value("Msun/pc**3")) ** (1 / 3), rtol=1e-6)
    np.testing.assert_allclose(d.neighbour_counts, 4 * np.pi / 3 * (1.936492 * 1.2348) ** 3, rtol=1e-3)


def test_glass_density_is_analytic_to_below_one_percent():
    box = 120.0
    pos = _glass(12, box) * unyt.pc                           # 1728 particles, mean 1 Msun/pc^3
    d = density(pos, 1e3 * unyt.Msun, boxsize=box * unyt.pc, kernel="cubic_spline", definition="gadget", n_ngb=64)
    rho = d.densities.to_value("Msun/pc**3")
    assert abs(np.median(rho) - 1.0) < 0.01                   # measured +0.2 %
    d2 = density(pos, 1e3 * unyt.Msun, boxsize=box * unyt.pc, n_ngb=200)
    assert abs(np.median(d2.densities.to_value("Msun/pc**3")) - 1.0) < 0.01


def test_poisson_noise_is_much_larger_than_glass_noise():
    rng = np.random.default_rng(1)
    box = 120.0
    glass = density(_glass(12, box) * unyt.pc, 1e3 * unyt.Msun, boxsize=box * unyt.pc).densities.d
    poisson = density(rng.uniform(0, box, (1728, 3)) * unyt.pc, 1e3 * unyt.Msun, boxsize=box * unyt.pc).densities.d
    assert np.std(poisson) > 5 * np.std(glass)


def _fig2_clump(nH, rng, m=1e5):
    """100 particles uniform in a sphere of density nH, one of them at the centre."""
    rho = float(nH_to_density(nH * unyt.cm**-3).to("Msun/pc**3"))
    rc = (3 * 100 * m / (4 * np.pi * rho)) ** (1 / 3)
    u = rng.normal(size=(99, 3))
    u /= np.linalg.norm(u, axis=1)[:, None]
    pos = np.vstack([[0.0, 0.0, 0.0], u * (rc * rng.uniform(0, 1, 99) ** (1 / 3))[:, None]])
    return pos, rho


def _fig2_smooth(nH, h_min_pc, m=1e5):
    """A lattice of density nH around the origin, wide enough for the kernel at max(h, h_min)."""
    rho = float(nH_to_density(nH * unyt.cm**-3).to("Msun/pc**3"))
    a = (m / rho) ** (1 / 3)
    kern = get_kernel("wendland_c2")
    reach = 1.3 * kern.gamma_k * max(h_min_pc, 1.2348 * a)
    k = int(np.ceil(reach / a))
    g = np.arange(-k, k + 1) * a
    pos = np.stack(np.meshgrid(g, g, g, indexing="ij"), -1).reshape(-1, 3)
    pos = pos[np.linalg.norm(pos, axis=1) < k * a]
    return pos, rho, int(np.argmin(np.linalg.norm(pos, axis=1)))


def test_fig2_clumped_gas_below_h_min_is_increasingly_underestimated():
    """Ploeckinger et al. (2023), Fig. 2 top: 100 particles of 1e5 Msun, h_min = 15.5 pc."""
    rng = np.random.default_rng(3)
    ratios = []
    clamped = []
    for lg in (2, 3, 4, 5, 6):
        pos, rho = _fig2_clump(10.0**lg, rng)
        d = density(pos * unyt.pc, 1e5 * unyt.Msun, h_min=15.5 * unyt.pc, particles=[0])
        ratios.append(float(d.densities[0].to_value("Msun/pc**3")) / rho)
        clamped.append(bool(d.at_h_min[0]))
        assert np.isnan(d.densities[1:]).all() and not d.recomputed[1:].any()
    assert clamped == [False, False, True, True, True]   # eq. (7): h = 38.3 pc (nH/100)^(-1/3)
    assert np.all(np.diff(ratios) < 0)                  # measured 1.43, 1.28, 0.91, 0.26, 0.034
    assert ratios[-1] < 0.05 and ratios[-2] < 0.3
    # without h_min the dense clump's centre is found again
    pos, rho = _fig2_clump(1e6, rng)
    d0 = density(pos * unyt.pc, 1e5 * unyt.Msun, particles=[0])
    assert 0.5 < float(d0.densities[0].to_value("Msun/pc**3")) / rho < 2.0


def test_fig2_smooth_gas_below_h_min_stays_accurate():
    """Ploeckinger et al. (2023), Fig. 2 bottom: homogeneous below h_min, the estimate is right."""
    for lg in (2, 4, 6):
        pos, rho, centre = _fig2_smooth(10.0**lg, 15.5)
        d = density(pos * unyt.pc, 1e5 * unyt.Msun, h_min=15.5 * unyt.pc, particles=[centre])
        ratio = float(d.densities[centre].to_value("Msun/pc**3")) / rho
        assert abs(ratio - 1.0) < 0.02                  # measured 1.018 (no clamp), 1.0004, 1.0000
        assert bool(d.at_h_min[centre]) == (lg >= 4)
