"""Initial conditions for the built-in integrator: Fig. 2, the free-fall test, a clumpy cloud.

* :func:`fig2_particles` and :func:`fig2_central_density`: the construction of Fig. 2 of
  Ploeckinger et al. (2023): particles of 1e5 Msun random in a volume of set density, either one
  clump of 100 particles (clumped below h_min) or a medium that stays uniform below h_min; the
  SPH density at the centre with ``h = max(h_correct, h_min)`` (eq. 7).
* :func:`free_fall_sphere` and :func:`measure_free_fall`: the free-fall test of Appendix A: a cold
  uniform sphere of mass M = 4 pi R^3 rho / 3 whose outer shell falls from rest in the softened
  potential of its mass, with the mass inside the shell constant (no shell crossing, the
  assumption of eq. A5). The sphere's mass sits in one central particle and the outer shell is
  a set of zero-mass tracer particles at radius R; the real leapfrog and direct-sum gravity
  integrate them, and the collapse time is the time the tracers first reach the centre.
* :func:`clumpy_cloud`: an isolated, cold (isothermal) cloud of gas clumps at a density below
  ``n_H,hmin`` that collapse under softened gravity. With a large h_min relative to the softening
  the collapsed gas sits below h_min and its stored density is underestimated (the runaway
  collapse of sec. 3.1); with a tiny h_min it is not.

Internal units: pc, Msun, Myr, K, n_H in cm^-3.

References
----------
Ploeckinger S., Nobels F. S. J., Schaller M., Schaye J., 2023, MNRAS, 528, 2930.
"""

from __future__ import annotations

import numpy as np

from ..errors import InvalidParameterError
from ..sph.kernels import get_kernel
from ..units import DEFAULT_ETA, G_INTERNAL, M_H_MSUN, PC_CM, X_H
from .integrator import Integrator, Particles, RunParameters

__all__ = [
    "SETUPS",
    "nH_to_rho",
    "rho_to_nH",
    "uniform_sphere",
    "fig2_particles",
    "fig2_central_density",
    "free_fall_sphere",
    "measure_free_fall",
    "newtonian_free_fall_time",
    "clumpy_cloud",
]


def nH_to_rho(nH_cm3):
    """Mass density (Msun/pc^3) of gas with hydrogen number density ``nH_cm3`` (rho = n_H m_H / X_H)."""
    return np.asarray(nH_cm3, dtype=float) * M_H_MSUN / X_H * PC_CM**3


def rho_to_nH(rho):
    """Hydrogen number density (cm^-3) of gas of mass density ``rho`` (Msun/pc^3)."""
    return np.asarray(rho, dtype=float) * X_H / M_H_MSUN / PC_CM**3


def newtonian_free_fall_time(rho):
    """t_ff,N = sqrt(3 pi / (32 G rho)) in Myr for rho in Msun/pc^3 (Ploeckinger et al. 2023, eq. A10)."""
    return np.sqrt(3.0 * np.pi / (32.0 * G_INTERNAL * np.asarray(rho, dtype=float)))


def uniform_sphere(n, radius, rng):
    """``n`` points uniformly random in a ball of ``radius`` about the origin, shape (n, 3)."""
    v = rng.normal(size=(n, 3))
    v /= np.linalg.norm(v, axis=1)[:, None]
    r = radius * rng.random(n) ** (1.0 / 3.0)
    return v * r[:, None]


def _fibonacci_sphere(n):
    """``n`` nearly evenly spread unit vectors (a Fibonacci lattice), shape (n, 3)."""
    k = np.arange(n) + 0.5
    z = 1.0 - 2.0 * k / n
    phi = np.pi * (1.0 + 5**0.5) * k
    s = np.sqrt(1.0 - z**2)
    return np.column_stack([s * np.cos(phi), s * np.sin(phi), z])


# ---------------------------------------------------------------------------------------------
# (a) Fig. 2

_FIG2_MAX_PARTICLES = 50_000  # each particle at h_min then has up to ~N neighbours


def fig2_particles(nH_cm3, *, clumped=True, n_clump=100, particle_mass=1e5, h_min=15.5, eta=DEFAULT_ETA,
                   kernel="wendland_c2", seed=0) -> Particles:
    """Particles of the Fig. 2 construction (Ploeckinger et al. 2023, sec. 3.1), at rest.

    Parameters
    ----------
    nH_cm3 : float
        The set density n_H in cm^-3 (1e2 to 1e6 in the paper).
    clumped : bool
        True: one clump of ``n_clump`` particles random in a sphere of that density, and nothing
        around it (top row of Fig. 2). False: the density is uniform out to beyond the larger of
        the correct support and the h_min support (bottom row).
    n_clump : int
        Particles in the clump (100 in the paper, about the number of neighbours).
    particle_mass : float, Msun
    h_min : float, pc
        Minimum smoothing length (SWIFT h; 15.5 pc in the paper: eps = 100 pc, h_min_ratio 0.1).
    eta, kernel
        Resolution eta and SPH kernel.
    seed : int

    Returns
    -------
    Particles
        Gas particles centred on the origin.
    """
    if nH_cm3 <= 0 or n_clump < 1 or particle_mass <= 0:
        raise InvalidParameterError("nH/n_clump/particle_mass", (nH_cm3, n_clump, particle_mass), "must be positive")
    rng = np.random.default_rng(seed)
    rho = float(nH_to_rho(nH_cm3))
    if clumped:
        radius = (3.0 * n_clump * particle_mass / (4.0 * np.pi * rho)) ** (1.0 / 3.0)
        n = n_clump
    else:
        k = get_kernel(kernel)
        h_correct = eta * (particle_mass / rho) ** (1.0 / 3.0)
        radius = 1.2 * k.gamma_k * max(h_correct, h_min)
        n = max(n_clump, int(round(4.0 / 3.0 * np.pi * radius**3 * rho / particle_mass)))
        if n > _FIG2_MAX_PARTICLES:
            raise InvalidParameterError(
                "nH", nH_cm3, f"a medium uniform out to 1.2 h_min supports ({radius:.0f} pc) needs {n:,} particles "
                f"(limit {_FIG2_MAX_PARTICLES:,}); lower nH or h_min (the paper: h_min = 15.5 pc, "
                "e.g. --softening 100pc --h-min-ratio 0.1)")
        radius = (3.0 * n * particle_mass / (4.0 * np.pi * rho)) ** (1.0 / 3.0)
    pos = uniform_sphere(n, radius, rng)
    return Particles(pos, np.zeros_like(pos), particle_mass, True)


def fig2_central_density(particles: Particles, *, nH_cm3, h_min=15.5, eta=DEFAULT_ETA, kernel="wendland_c2"):
    """SPH density at the centre, with h = max(h_correct, h_min) as in Fig. 2.

    ``h_correct`` is eq. 7, ``h = eta (m_B / rho)^(1/3)`` at the set density.

    Returns
    -------
    nH_sph : float, cm^-3
        The SPH estimate of n_H at the origin.
    h_used : float, pc
    """
    k = get_kernel(kernel)
    m = float(np.mean(particles.masses))
    h_correct = eta * (m / float(nH_to_rho(nH_cm3))) ** (1.0 / 3.0)
    h = max(h_correct, h_min)
    r = np.linalg.norm(particles.positions, axis=1)
    rho = float(np.sum(particles.masses * k.w(r, k.support(h))))
    return float(rho_to_nH(rho)), h


# ---------------------------------------------------------------------------------------------
# (b) free fall


def free_fall_sphere(nH_cm3, radius, n_tracers=12) -> Particles:
    """A cold sphere for the free-fall test: its mass in a central particle, tracers on its surface.

    Parameters
    ----------
    nH_cm3 : float
        Density of the uniform sphere, cm^-3.
    radius : float, pc
        Its radius R.
    n_tracers : int
        Zero-mass test particles spread over the surface r = R.

    Returns
    -------
    Particles
        Particle 0 holds M = 4 pi R^3 rho / 3; particles 1..n_tracers are the tracers (stars:
        no SPH), all at rest.
    """
    if radius <= 0 or nH_cm3 <= 0 or n_tracers < 1:
        raise InvalidParameterError("nH/radius/n_tracers", (nH_cm3, radius, n_tracers), "must be positive")
    mass = 4.0 / 3.0 * np.pi * radius**3 * float(nH_to_rho(nH_cm3))
    pos = np.vstack([np.zeros((1, 3)), radius * _fibonacci_sphere(n_tracers)])
    masses = np.zeros(n_tracers + 1)
    masses[0] = mass
    return Particles(pos, np.zeros_like(pos), masses, False)


def measure_free_fall(nH_cm3, radius, softening, kernel="wendland_c2", *, steps=2000, n_tracers=12):
    """Collapse time of the free-fall sphere with the built-in integrator, over t_ff,N.

    Runs :class:`~snapcheck.synth.integrator.Integrator` (KDK leapfrog, direct-sum softened
    gravity) on :func:`free_fall_sphere` with a constant step of ``t_guess / steps``, where
    ``t_guess`` is the Plummer fit (eq. A19) or Wendland fit (eq. A34), and records when each
    tracer crosses the centre (linear interpolation in time of its radial coordinate).

    Parameters
    ----------
    nH_cm3 : float, cm^-3
    radius : float, pc
    softening : float, pc
        Plummer-equivalent epsilon (f = eps / R).
    kernel : {"wendland_c2", "plummer"}
    steps : int
        Time steps per (fitted) free-fall time.
    n_tracers : int

    Returns
    -------
    ratio : float
        Mean collapse time of the tracers divided by t_ff,N (eq. A10).
    spread : float
        Largest relative deviation of a tracer's time from the mean (isotropy check).
    """
    p = free_fall_sphere(nH_cm3, radius, n_tracers)
    rho = float(nH_to_rho(nH_cm3))
    t_ffn = float(newtonian_free_fall_time(rho))
    f = softening / radius
    if kernel == "plummer":
        fit = (1.0 + 2.0 ** (2.0 / 3.0) * f**2) ** 0.75
    else:
        fit = (1.0 + (3.0 * f) ** 3 / 7.0) ** 0.5
    dt = fit * t_ffn / steps
    params = RunParameters(softening=softening, gravity_kernel=kernel, hydro=False, dt_max=dt, dt_min=dt)
    run = Integrator(p, params)
    directions = p.positions[1:] / radius
    crossing = np.full(n_tracers, np.nan)
    prev = np.full(n_tracers, radius)
    t_prev = 0.0
    for _ in range(int(3 * steps)):
        run.step(dt)
        x = np.einsum("ij,ij->i", p.positions[1:] - p.positions[0], directions)
        new = np.isnan(crossing) & (x <= 0.0)
        crossing[new] = t_prev + dt * prev[new] / (prev[new] - x[new])
        prev, t_prev = x, p.time
        if not np.isnan(crossing).any():
            break
    t = float(np.mean(crossing))
    return t / t_ffn, float(np.max(np.abs(crossing / t - 1.0)))


# ---------------------------------------------------------------------------------------------
# (c) clumpy cloud


def clumpy_cloud(n_particles=4000, *, particles_per_clump=200, particle_mass=1e5, nH_clump=5.0,
                 nH_cloud=0.3, seed=1) -> Particles:
    """An isolated cloud of uniform gas clumps at rest (setup (c)).

    The particles are split into clumps of about ``particles_per_clump`` (their masses vary by a
    factor ~2 so they do not all collapse at once), each a uniform ball at ``nH_clump``. The
    clump centres are random in a sphere whose mean density (all mass over its volume) is
    ``nH_cloud``, and clumps do not overlap. With the default values (n_H = 5 cm^-3 < n_H,hmin
    = 12 cm^-3 for h_min = 77.5 pc) only a few per cent of the particles (Poisson fluctuations)
    start at h_min: the clumps must collapse first.

    Parameters
    ----------
    n_particles : int
    particles_per_clump : int
        Mean particles per clump (several times the ~58 neighbours).
    particle_mass : float, Msun
    nH_clump : float, cm^-3
    nH_cloud : float, cm^-3
        Mean density of the whole cloud (sets its radius).
    seed : int

    Returns
    -------
    Particles
        Gas particles centred on the centre of mass, at rest.
    """
    if n_particles < particles_per_clump or particles_per_clump < 10:
        raise InvalidParameterError("n_particles", n_particles,
                                    f"needs at least particles_per_clump = {particles_per_clump} (>= 10)")
    if nH_clump <= nH_cloud or nH_cloud <= 0:
        raise InvalidParameterError("nH_clump", nH_clump, f"must exceed nH_cloud = {nH_cloud} > 0")
    rng = np.random.default_rng(seed)
    n_clumps = max(1, int(round(n_particles / particles_per_clump)))
    weights = rng.uniform(0.6, 1.4, n_clumps)
    counts = np.floor(weights / weights.sum() * n_particles).astype(int)
    counts[: n_particles - counts.sum()] += 1
    rho_clump = float(nH_to_rho(nH_clump))
    radii = (3.0 * counts * particle_mass / (4.0 * np.pi * rho_clump)) ** (1.0 / 3.0)
    cloud_radius = (3.0 * n_particles * particle_mass / (4.0 * np.pi * float(nH_to_rho(nH_cloud)))) ** (1.0 / 3.0)
    centres = np.zeros((n_clumps, 3))
    for c in range(n_clumps):
        for _ in range(10000):
            x = uniform_sphere(1, max(cloud_radius - radii[c], 0.0), rng)[0]
            if c == 0 or np.all(np.linalg.norm(centres[:c] - x, axis=1) > radii[:c] + radii[c]):
                break
        centres[c] = x
    pos = np.vstack([centres[c] + uniform_sphere(counts[c], radii[c], rng) for c in range(n_clumps)])
    pos -= pos.mean(axis=0)
    return Particles(pos, np.zeros_like(pos), particle_mass, True)


SETUPS = {
    "clumpy_cloud": clumpy_cloud,
    "free_fall": free_fall_sphere,
    "fig2": fig2_particles,
}
"""Setup builders by name (the ``snapcheck synth --setup`` names are ``SETUP_NAMES`` in :mod:`snapcheck.synth.run`)."""
