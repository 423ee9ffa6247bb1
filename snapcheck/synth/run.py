"""Synthesise a run of one of the setups and write it as a SWIFT-like or Gadget-4-like snapshot.

:func:`synthesise` builds the initial conditions of a named setup, evolves them with the built-in
integrator (for the dynamical setups) and returns a :class:`SynthRun`; :func:`write_snapshot`
writes it through :mod:`snapcheck.io.write` with the metadata the readers use (softening,
h_min / h_min_ratio, eta, kernel, units, equation of state), so that :func:`snapcheck.open` and
the audit read it like a real run.

The public functions take unyt quantities; :class:`SynthRun` holds the internal float64 state
(pc, Msun, Myr).

Setups (``setup=``)
    ``clumpy_cloud``  isolated cold clumpy cloud that collapses (setup (c)); default 32 Myr.
    ``cold_sphere``   pressure-less uniform gas sphere collapsing in softened gravity (free fall).
    ``fig2_clumped``  Fig. 2, top row: one clump of 100 particles, no dynamics.
    ``fig2_smooth``   Fig. 2, bottom row: gas uniform below h_min, no dynamics.
"""

from __future__ import annotations

import os
from dataclasses import dataclass, field

import numpy as np
import unyt

from ..errors import InvalidParameterError
from ..sph.kernels import get_kernel
from ..units import DEFAULT_ETA, GAMMA, MU, X_H, to_internal
from . import setups
from .integrator import Integrator, Particles, RunParameters, isothermal_cs2, update_gas_density

__all__ = ["SETUP_NAMES", "SynthRun", "synthesise", "write_snapshot", "write_outputs", "output_paths",
           "output_times", "h_min_from_ratio", "eta_for_gadget"]

SETUP_NAMES = ("clumpy_cloud", "cold_sphere", "fig2_clumped", "fig2_smooth")
"""Setups that :func:`synthesise` and ``snapcheck synth --setup`` know."""

_DEFAULT_T_END = {"clumpy_cloud": 32.0, "cold_sphere": 40.0, "fig2_clumped": 0.0, "fig2_smooth": 0.0}


def h_min_from_ratio(h_min_ratio, softening_pc, kernel="wendland_c2"):
    """SWIFT's minimum smoothing length, h_min = h_min_ratio * 3 eps / gamma_k, in pc.

    Examples
    --------
    >>> round(h_min_from_ratio(0.25, 200.0), 2)       # the SWIFT fixture's 77.46 pc
    77.46
    """
    return float(h_min_ratio) * 3.0 * float(softening_pc) / get_kernel(kernel).gamma_k


@dataclass
class SynthRun:
    """A synthesised run: particles at the end time and the parameters that made them.

    Attributes
    ----------
    setup : str
    particles : Particles
        Internal units (pc, pc/Myr, Msun, Myr).
    params : RunParameters
    h_min_ratio : float
    steps : int
        Integrator steps taken.
    info : dict
        Setup parameters, recorded in the snapshot's ``/Parameters`` as ``Synth:*``.
    outputs : list of (Particles, int)
        Copies of the particles at each output time of a run with several outputs, with the
        steps taken until then (the last is the end state); empty for a single output.
    """

    setup: str
    particles: Particles
    params: RunParameters
    h_min_ratio: float
    steps: int = 0
    info: dict = field(default_factory=dict)
    outputs: list = field(default_factory=list)

    def output_runs(self) -> list:
        """One :class:`SynthRun` per output (``[self]`` for a single output), for :func:`write_snapshot`."""
        if not self.outputs:
            return [self]
        return [SynthRun(self.setup, p, self.params, self.h_min_ratio, steps, self.info)
                for p, steps in self.outputs]


def output_times(t_end, outputs):
    """Times (Myr) of ``outputs`` snapshots of a run to ``t_end``: SWIFT-like, the first at t = 0.

    ``outputs = 1`` gives ``[t_end]``; ``outputs = n > 1`` gives ``n`` times evenly spaced from 0 to
    ``t_end`` (SWIFT writes snapshot 0000 at the start of a run).

    Examples
    --------
    >>> output_times(40.0, 5)
    [0.0, 10.0, 20.0, 30.0, 40.0]
    """
    n = int(outputs)
    if n < 1:
        raise InvalidParameterError("outputs", outputs, "must be at least 1")
    if n == 1:
        return [float(t_end)]
    return [float(t_end) * k / (n - 1) for k in range(n)]


def output_paths(path, outputs, format="swift"):
    """File names of a run's outputs: ``path`` itself for one output, else numbered files.

    SWIFT numbers its snapshots with four digits (``name_0000.hdf5``), Gadget-4 with three
    (``name_000.hdf5``); the number is inserted before ``.hdf5``.

    Examples
    --------
    >>> output_paths("run/cloud.hdf5", 3)
    ['run/cloud_0000.hdf5', 'run/cloud_0001.hdf5', 'run/cloud_0002.hdf5']
    >>> output_paths("cloud.hdf5", 2, format="gadget")
    ['cloud_000.hdf5', 'cloud_001.hdf5']
    """
    path = os.fspath(path)
    n = int(outputs)
    if n == 1:
        return [path]
    stem = path.removesuffix(".hdf5")
    digits = 3 if str(format).lower().startswith("gadget") else 4
    return [f"{stem}_{k:0{digits}d}.hdf5" for k in range(n)]


def synthesise(setup="clumpy_cloud", *, n_particles=3000, softening=200 * unyt.pc, h_min_ratio=0.25,
               t_end=None, temperature=100 * unyt.K, particle_mass=1e5 * unyt.Msun, seed=1,
               gravity_kernel="wendland_c2", kernel="wendland_c2", eta=DEFAULT_ETA, star_formation=False,
               sf_efficiency=0.0032, sf_nH_threshold=0.1 * unyt.cm**-3, sf_T_max=1000 * unyt.K,
               sf_criterion="threshold", outputs=1, cloud=None, stiffening_nH=None, stiffening_gamma=2.0, nH=None, progress=False,
               initial=None) -> SynthRun:
    """Build and evolve one of :data:`SETUP_NAMES`.

    Parameters
    ----------
    setup : str
        A name of :data:`SETUP_NAMES`.
    n_particles : int
        Gas particles (ignored by ``fig2_*``, which use the paper's 100-particle clump).
    softening : unyt_quantity, length
        Plummer-equivalent softening epsilon.
    h_min_ratio : float
        SWIFT's ``SPH:h_min_ratio``: h_min = h_min_ratio * 3 eps / gamma_k (0.25 gives 77.5 pc
        at eps = 200 pc).
    t_end : unyt_quantity, time, optional
        End time (default 32 Myr for ``clumpy_cloud``, 40 Myr for ``cold_sphere``, 0 for Fig. 2).
    temperature : unyt_quantity, temperature
        Isothermal gas temperature.
    particle_mass : unyt_quantity, mass
    seed : int
        Seed of the initial conditions (and of star formation).
    gravity_kernel : {"wendland_c2", "plummer"}
    kernel : str
        SPH kernel.
    eta : float
        Resolution eta.
    star_formation : bool
        Stochastic star formation (eq. 14): a gas particle denser than ``sf_nH_threshold`` and
        colder than ``sf_T_max`` becomes a star with probability ``1 - exp(-e_sf dt / t_ff,N)``;
        the star keeps the gas particle's position, velocity, mass and ID, and its birth time
        is written as the codes write it (SWIFT ``BirthTimes``, Gadget-4 ``StellarFormationTime``).
    sf_efficiency : float
        e_sf of eq. 14 (default 0.0032, the paper's 0.32 %).
    sf_nH_threshold : unyt_quantity, number density
        Star formation needs n_H above this (default 0.1 cm^-3, the paper's).
    sf_T_max : unyt_quantity, temperature
        Star formation needs T below this (default 1000 K, the paper's).
    sf_criterion : {"threshold", "jeans"}
        ``"threshold"`` (default): the thresholds above only (the paper's runs). ``"jeans"``: the
        particle must also be Jeans-unstable at its own SPH density, its mass above the Newtonian
        Jeans mass with the sound speed of the equation of state
        (:func:`~snapcheck.synth.integrator.jeans_mass`).
    outputs : int
        Snapshots to keep: 1 (the end state) or n > 1 evenly spaced from t = 0 to ``t_end``
        (:func:`output_times`), in :attr:`SynthRun.outputs`.
    cloud : dict, optional
        Keyword arguments of :func:`~snapcheck.synth.setups.clumpy_cloud` (``nH_clump``,
        ``nH_cloud``, ``particles_per_clump``; densities as unyt quantities or floats in cm^-3).
    stiffening_nH : unyt_quantity, number density, optional
        Barotropic stiffening: above this n_H the pressure is
        ``P = c_s^2 rho [1 + (rho / rho_c)^(gamma - 1)]`` (an effective equation of state, an
        unresolved pressure floor as in the paper's eq. 12, evaluated at the SPH density);
        default None: isothermal gas.
    stiffening_gamma : float
        Barotropic index above ``stiffening_nH`` (default 2).
    nH : unyt_quantity, number density, optional
        Set density of ``fig2_*`` (default 1e5 cm^-3) and ``cold_sphere`` (default 2 cm^-3).
    progress : bool
        Show a tqdm bar.
    initial : Particles, optional
        Start from these particles instead of building the setup's ICs (a copy is evolved).

    Returns
    -------
    SynthRun
    """
    if setup not in SETUP_NAMES:
        raise InvalidParameterError("setup", setup, f"unknown; known: {', '.join(SETUP_NAMES)}")
    if not (np.isfinite(h_min_ratio) and h_min_ratio >= 0):
        raise InvalidParameterError("h_min_ratio", h_min_ratio, "must be >= 0")
    n_particles = int(n_particles)
    if n_particles < 10 and setup in ("clumpy_cloud", "cold_sphere"):
        raise InvalidParameterError("n_particles", n_particles, "must be at least 10")
    eps = to_internal(softening, "length", "softening")
    if eps <= 0:
        raise InvalidParameterError("softening", softening, "must be positive")
    T = to_internal(temperature, "temperature", "temperature")
    m = to_internal(particle_mass, "mass", "particle_mass")
    if m <= 0:
        raise InvalidParameterError("particle_mass", particle_mass, "must be positive")
    t1 = _DEFAULT_T_END[setup] if t_end is None else to_internal(t_end, "time", "t_end")
    if t1 < 0:
        raise InvalidParameterError("t_end", t_end, "must be >= 0")
    h_min = h_min_from_ratio(h_min_ratio, eps, kernel)
    sf_n = to_internal(sf_nH_threshold, "number_density", "sf_nH_threshold")
    sf_T = to_internal(sf_T_max, "temperature", "sf_T_max")
    if not (np.isfinite(sf_efficiency) and 0 <= sf_efficiency <= 1):
        raise InvalidParameterError("sf_efficiency", sf_efficiency, "must be between 0 and 1")
    times = output_times(t1, outputs)
    rho_c = 0.0
    if stiffening_nH is not None:
        n_c = to_internal(stiffening_nH, "number_density", "stiffening_nH")
        if not n_c > 0:
            raise InvalidParameterError("stiffening_nH", stiffening_nH, "must be positive")
        rho_c = float(setups.nH_to_rho(n_c))
    params = RunParameters(rho_c=rho_c, gamma_b=float(stiffening_gamma), softening=eps, gravity_kernel=gravity_kernel, h_min=h_min, eta=eta, kernel=kernel,
                           temperature=T, star_formation=star_formation, seed=seed,
                           hydro=setup != "cold_sphere", sf_efficiency=float(sf_efficiency),
                           sf_nH_threshold=float(sf_n), sf_T_max=float(sf_T),
                           sf_criterion=str(sf_criterion))
    info = {"setup": setup, "seed": seed, "n_particles": n_particles, "t_end_Myr": t1}
    if rho_c > 0:
        info.update(stiffening_nH_cm3=float(setups.rho_to_nH(rho_c)), stiffening_gamma=float(stiffening_gamma))
    if star_formation:
        info.update(sf_efficiency=float(sf_efficiency), sf_nH_threshold_cm3=float(sf_n), sf_T_max_K=float(sf_T),
                    sf_criterion=str(sf_criterion))
    cloud_kw = _cloud_keywords(cloud)
    if initial is not None:
        p = initial.copy()
        if setup == "clumpy_cloud" and cloud is not None:
            info.update({_CLOUD_INFO[k]: v for k, v in cloud_kw.items()})
    elif setup == "clumpy_cloud":
        p = setups.clumpy_cloud(n_particles, particle_mass=m, seed=seed, **cloud_kw)
        full = {"nH_clump": 5.0, "nH_cloud": 0.3, "particles_per_clump": 200, **cloud_kw}
        info.update({_CLOUD_INFO[k]: v for k, v in full.items()})
    elif setup == "cold_sphere":
        n = 2.0 if nH is None else to_internal(nH, "number_density", "nH")
        rho = float(setups.nH_to_rho(n))
        radius = (3.0 * n_particles * m / (4.0 * np.pi * rho)) ** (1.0 / 3.0)
        pos = setups.uniform_sphere(n_particles, radius, np.random.default_rng(seed))
        p = Particles(pos, np.zeros_like(pos), m, True)
        info.update(nH_cm3=n, radius_pc=radius)
    else:
        n = 1e5 if nH is None else to_internal(nH, "number_density", "nH")
        p = setups.fig2_particles(n, clumped=setup == "fig2_clumped", particle_mass=m, h_min=h_min,
                                  eta=eta, kernel=kernel, seed=seed)
        info.update(nH_cm3=n)
    if t1 == 0:  # no dynamics (the Fig. 2 setups): densities only, no O(N^2) gravity
        update_gas_density(p, params)
        return SynthRun(setup, p, params, float(h_min_ratio), 0, info)
    run = Integrator(p, params)
    kept = []
    for t in times:
        run.run(t, progress=progress)
        if len(times) > 1:
            kept.append((p.copy(), run.steps))
    return SynthRun(setup, p, params, float(h_min_ratio), run.steps, info, kept)


_CLOUD_INFO = {"nH_clump": "nH_clump_cm3", "nH_cloud": "nH_cloud_cm3", "particles_per_clump": "particles_per_clump"}


def _cloud_keywords(cloud) -> dict:
    """``clumpy_cloud`` keywords from ``cloud`` (densities in cm^-3 as floats)."""
    out = {}
    for key, value in (cloud or {}).items():
        if key not in _CLOUD_INFO:
            raise InvalidParameterError("cloud", key, f"unknown; known: {', '.join(_CLOUD_INFO)}")
        if key.startswith("nH"):
            value = to_internal(value, "number_density", key) if isinstance(value, unyt.unyt_array) else float(value)
        else:
            value = int(value)
        out[key] = value
    return out


def _box_and_shift(pos, margin):
    lo = pos.min(axis=0) - margin
    hi = pos.max(axis=0) + margin
    side = float(np.max(hi - lo))
    centre = 0.5 * (lo + hi)
    return side, 0.5 * side - centre


def write_snapshot(path, run: SynthRun, *, format="swift") -> None:
    """Write a :class:`SynthRun` as a SWIFT-like (``"swift"``) or Gadget-4-like (``"gadget"``) file.

    The particles are shifted into a cubic box with a margin of several kernel supports and the
    softening on each side (the run itself is isolated; the SWIFT file says so with
    ``InitialConditions:periodic = 0``). Gas gets coordinates, velocities, masses, IDs, SPH
    densities and smoothing lengths (SWIFT's h; the Gadget writer stores the support), internal
    energies and temperatures of the isothermal equation of state; stars formed in the run get
    birth times.

    Parameters
    ----------
    path : str or os.PathLike
    run : SynthRun
    format : {"swift", "gadget"}

    Raises
    ------
    InvalidParameterError
        For an unknown format.
    """
    from ..io.write import write_gadget4, write_swift

    fmt = str(format).lower()
    if fmt in ("gadget4", "gadget-4"):
        fmt = "gadget"
    if fmt not in ("swift", "gadget"):
        raise InvalidParameterError("format", format, "must be 'swift' or 'gadget'")
    p, prm = run.particles, run.params
    k = get_kernel(prm.kernel)
    gas = p.is_gas
    h = p.smoothing_lengths[gas]
    margin = 4.0 * max(k.gamma_k * float(np.nanmax(h)) if h.size else 0.0, 3.0 * prm.softening)
    side, shift = _box_and_shift(p.positions, margin)
    cs2 = isothermal_cs2(prm.temperature)
    u_int = cs2 / (GAMMA - 1.0)  # internal energy per unit mass of the isothermal gas, (pc/Myr)^2
    # a barotropic gas is written with its effective temperature T (1 + (rho/rho_c)^(gamma_b - 1)) at
    # the stored SPH density, the way codes write gas on an effective equation of state
    factor = np.ones(int(gas.sum()))
    if prm.rho_c > 0:
        factor = 1.0 + (p.densities[gas] / prm.rho_c) ** (prm.gamma_b - 1.0)

    def columns(sel):
        return {
            "coordinates": unyt.unyt_array(p.positions[sel] + shift, "pc"),
            "velocities": unyt.unyt_array(p.velocities[sel], "pc/Myr"),
            "masses": unyt.unyt_array(p.masses[sel], "Msun"),
            "particle_ids": p.particle_ids[sel].astype(np.int64),
        }

    gas_cols = columns(gas)
    gas_cols.update(
        densities=unyt.unyt_array(p.densities[gas], "Msun/pc**3"),
        smoothing_lengths=unyt.unyt_array(h, "pc"),
        internal_energies=unyt.unyt_array(u_int * factor, "pc**2/Myr**2"),
        temperatures=unyt.unyt_array(prm.temperature * factor, "K"),
    )
    stars = None
    if (~gas).any():
        stars = columns(~gas)
        birth = p.birth_times[~gas]
        if np.isfinite(birth).any():
            # stars of the initial conditions: SWIFT writes a birth time of -1 (internal units), Gadget-4 a
            # formation time of 0
            from ..io.write import SWIFT_UNITS

            ic = -float(unyt.unyt_quantity(SWIFT_UNITS["length"] / SWIFT_UNITS["velocity"], "s").to("Myr")) \
                if fmt == "swift" else 0.0
            stars["birth_times"] = unyt.unyt_array(np.where(np.isfinite(birth), birth, ic), "Myr")
    extra = {f"Synth:{key}": value for key, value in run.info.items()}
    extra.update({"Synth:gravity_kernel": prm.gravity_kernel, "Synth:steps": run.steps,
                  "Synth:temperature_K": prm.temperature, "Synth:mu": MU})
    common = dict(boxsize=side * unyt.pc, time=p.time * unyt.Myr, gas=gas_cols, stars=stars,
                  softening=prm.softening * unyt.pc, kernel=prm.kernel, parameters=extra)
    os.makedirs(os.path.dirname(os.path.abspath(os.fspath(path))), exist_ok=True)
    isothermal = prm.rho_c <= 0
    if fmt == "swift":
        eos = {"equation_of_state": "Isothermal gas", "isothermal_internal_energy": u_int * unyt.pc**2 / unyt.Myr**2} \
            if isothermal else {"equation_of_state": "Barotropic gas"}
        write_swift(path, h_min_ratio=run.h_min_ratio, eta=prm.eta, hydrogen_mass_fraction=X_H, periodic=False,
                    **eos, **common)
    else:
        n_ngb = 4.0 * np.pi / 3.0 * (k.gamma_k * prm.eta) ** 3
        frac = k.gamma_k * prm.h_min / (2.8 * prm.softening)
        write_gadget4(path, des_num_ngb=int(round(n_ngb)), min_gas_hsml_fractional=frac, isothermal=isothermal,
                      **common)


def write_outputs(path, run: SynthRun, *, format="swift") -> list:
    """Write every output of ``run`` (:func:`output_paths` names them); return the paths written.

    A run with one output is written to ``path`` itself; with several, to the numbered files
    ``name_0000.hdf5 ...`` (SWIFT) or ``name_000.hdf5 ...`` (Gadget-4), in time order, so that
    ``snapcheck audit name_*.hdf5`` sees the outputs of one run (the report's time series).
    """
    runs = run.output_runs()
    paths = output_paths(path, len(runs), format)
    for target, one in zip(paths, runs, strict=True):
        write_snapshot(target, one, format=format)
    return paths


def eta_for_gadget(kernel="wendland_c2", eta=DEFAULT_ETA):
    """The eta whose neighbour number (4 pi / 3)(gamma_k eta)^3 is the integer Gadget's DesNumNgb stores."""
    k = get_kernel(kernel)
    n = round(4.0 * np.pi / 3.0 * (k.gamma_k * eta) ** 3)
    return (3.0 * n / (4.0 * np.pi)) ** (1.0 / 3.0) / k.gamma_k
