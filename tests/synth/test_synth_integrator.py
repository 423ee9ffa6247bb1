"""KDK leapfrog: the softened free fall of Appendix A, energy and momentum conservation, star formation."""

import numpy as np
import pytest
import unyt
from scipy.integrate import quad

from snapcheck import criteria
from snapcheck.synth.integrator import Integrator, Particles, RunParameters
from snapcheck.synth.setups import measure_free_fall, newtonian_free_fall_time, nH_to_rho, uniform_sphere

F_VALUES = [0.1, 0.3, 1.0, 3.0, 10.0]


def _potential(r, eps, kernel):
    """phi(r) / (G M) of a softened point mass (eq. A15, A24)."""
    if kernel == "plummer":
        return -1.0 / np.sqrt(r * r + eps * eps)
    H = 3.0 * eps
    u = r / H
    if u >= 1.0:
        return -1.0 / r
    return -(-3 * u**7 + 15 * u**6 - 28 * u**5 + 21 * u**4 - 7 * u**2 + 3) / H


def _free_fall_ratio_by_quadrature(f, kernel):
    """t(R -> 0) / t_ff,N for a test mass falling from rest at R = 1 (G M = 1), r = 1 - s^2."""
    eps = f

    def integrand(s):
        if s == 0.0:
            dphi = (_potential(1.0, eps, kernel) - _potential(1.0 - 1e-9, eps, kernel)) / 1e-9
            return 2.0 / np.sqrt(2.0 * dphi)
        return 2.0 * s / np.sqrt(2.0 * (_potential(1.0, eps, kernel) - _potential(1.0 - s * s, eps, kernel)))

    kink = [np.sqrt(1.0 - 3.0 * eps)] if kernel == "wendland_c2" and 3.0 * eps < 1.0 else None
    t = quad(integrand, 0.0, 1.0, limit=200, points=kink, epsabs=0, epsrel=1e-10)[0]
    return t / (np.pi / 2.0 * np.sqrt(1.0 / 2.0))


@pytest.mark.parametrize("kernel", ["plummer", "wendland_c2"])
@pytest.mark.parametrize("f", F_VALUES)
def test_free_fall_time_matches_exact_softened_free_fall_of_criteria_within_2_percent(kernel, f):
    """Ploeckinger et al. (2023), App. A: (A18) Plummer, (A29)/(A33) Wendland C2, f = eps / R."""
    nH, R = 2.0, 300.0
    measured, spread = measure_free_fall(nH, R, f * R, kernel, steps=1000)
    exact = criteria.free_fall_time(nH * unyt.cm**-3, R * unyt.pc, f * R * unyt.pc, kernel=kernel, method="exact")
    t_ffn = newtonian_free_fall_time(nH_to_rho(nH))
    assert measured * t_ffn == pytest.approx(float(exact.to_value("Myr")), rel=0.02)
    assert spread < 1e-9   # every tracer of the shell arrives together


@pytest.mark.parametrize("kernel", ["plummer", "wendland_c2"])
def test_free_fall_matches_independent_quadrature_of_the_softened_potential(kernel):
    """The same check against a quadrature of t = int dr / sqrt(2 (phi(R) - phi(r))), no criteria code."""
    for f in F_VALUES:
        measured, _ = measure_free_fall(1.0, 100.0, f * 100.0, kernel, steps=1000)
        assert measured == pytest.approx(_free_fall_ratio_by_quadrature(f, kernel), rel=1e-4)
    # the paper's numbers (sec. A2): Plummer slows the free fall x2.0 at f = 1 and x45 at f = 10
    if kernel == "plummer":
        assert _free_fall_ratio_by_quadrature(10.0, kernel) == pytest.approx(45.0, rel=0.01)


def _cold_sphere(n=150, seed=0, radius=500.0):
    rng = np.random.default_rng(seed)
    pos = uniform_sphere(n, radius, rng)
    vel = rng.normal(0, 3.0, (n, 3))
    return Particles(pos, vel, 1e5, True)


@pytest.mark.parametrize("kernel", ["plummer", "wendland_c2"])
def test_gravity_only_run_conserves_energy_and_momentum(kernel):
    p = _cold_sphere()
    run = Integrator(p, RunParameters(softening=50.0, gravity_kernel=kernel, hydro=False, eta_grav=0.01))
    e0 = run.energies().total
    p0 = (p.masses[:, None] * p.velocities).sum(axis=0)
    run.run(40.0)
    e1 = run.energies().total
    p1 = (p.masses[:, None] * p.velocities).sum(axis=0)
    scale = np.sum(p.masses * np.linalg.norm(p.velocities, axis=1))
    assert abs(e1 / e0 - 1) < 2e-3           # stated tolerance: 0.2 % over ~1.3 free-fall times
    assert np.all(np.abs(p1 - p0) < 1e-12 * scale)


@pytest.mark.slow
def test_inviscid_sph_run_conserves_energy_with_h_min_clamp():
    """E = kinetic + softened potential + sum m c_s^2 ln(rho) (isothermal), viscosity off."""
    p = _cold_sphere(n=300, radius=300.0)
    prm = RunParameters(softening=50.0, h_min=20.0, temperature=2000.0, alpha_visc=0.0, cfl=0.05, eta_grav=0.01)
    run = Integrator(p, prm)
    e0 = run.energies()
    run.run(15.0)
    e1 = run.energies()
    assert 0 < p.at_h_min.sum() < len(p)     # the clamp is active for part of the gas
    assert abs(e1.total - e0.total) < 5e-3 * (abs(e0.potential) + abs(e0.kinetic))


@pytest.mark.slow
def test_viscous_sph_run_conserves_momentum_to_round_off():
    p = _cold_sphere(n=300, radius=300.0)
    run = Integrator(p, RunParameters(softening=50.0, h_min=20.0, temperature=100.0))
    p0 = (p.masses[:, None] * p.velocities).sum(axis=0)
    run.run(10.0)
    p1 = (p.masses[:, None] * p.velocities).sum(axis=0)
    scale = np.sum(p.masses * np.linalg.norm(p.velocities, axis=1))
    assert run.steps > 5
    assert np.all(np.abs(p1 - p0) < 1e-12 * scale)


def test_star_formation_converts_dense_cold_gas_at_the_eq14_rate():
    """Rate m e_sf / t_ff,N (eq. 14): with e_sf = 1 the expected converted fraction is 1 - exp(-dt / t_ff)."""
    rng = np.random.default_rng(1)
    pos = uniform_sphere(2000, 120.0, rng)
    p = Particles(pos, np.zeros_like(pos), 1e5, True)
    prm = RunParameters(softening=1000.0, temperature=100.0, star_formation=True, sf_efficiency=1.0,
                        hydro=False, seed=3)
    run = Integrator(p, prm)
    rho = p.densities.copy()
    expected = np.sum(1 - np.exp(-0.5 / newtonian_free_fall_time(rho)))
    run.step(0.5)
    formed = (~p.is_gas).sum()
    assert formed == pytest.approx(expected, abs=4 * np.sqrt(expected))
    assert np.all(p.birth_times[~p.is_gas] == pytest.approx(0.5))
    assert np.all(np.isnan(p.birth_times[p.is_gas]))
    assert p.masses.sum() == pytest.approx(2000 * 1e5)


@pytest.mark.slow
def test_uniform_n_body_sphere_follows_the_exact_free_fall_when_softening_dominates():
    """A genuine uniform sphere of 500 particles, f = eps / R = 10 (Wendland C2, harmonic core).

    With eps >> R every pair force is ~14 G m r / H^3, the same as the paper's model of the mass
    at the centre (eq. A5), so the outer shell collapses at the exact time of (A29). At f ~ 1 the
    pairwise-softened sphere is slower than the model (measured +12 % at f = 1, +15 % at f = 0.3:
    the softened pull of the spread-out interior is weaker than that of a central point mass),
    which is why measure_free_fall uses the model itself.
    """
    rng = np.random.default_rng(0)
    n, R, nH, f = 500, 300.0, 2.0, 10.0
    mass = 4 / 3 * np.pi * R**3 * float(nH_to_rho(nH))
    pos = uniform_sphere(n, R, rng)
    p = Particles(pos, np.zeros_like(pos), mass / n, False)
    exact = float(criteria.free_fall_time(nH * unyt.cm**-3, R * unyt.pc, f * R * unyt.pc,
                                          kernel="wendland_c2").to_value("Myr"))
    dt = exact / 400
    run = Integrator(p, RunParameters(softening=f * R, hydro=False, dt_max=dt, dt_min=dt))
    outer = np.linalg.norm(pos, axis=1) > 0.9 * R
    times, radii = [], []
    while p.time < 1.3 * exact:
        run.step(dt)
        times.append(p.time)
        radii.append(np.mean(np.linalg.norm(p.positions[outer] - p.positions.mean(axis=0), axis=1)))
    k = int(np.argmin(radii))
    assert times[k] == pytest.approx(exact, rel=0.02)
    assert radii[k] < 0.01 * R
