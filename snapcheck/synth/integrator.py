"""Kick-drift-kick leapfrog for gas and star particles: softened gravity, SPH with h_min, star formation.

One global time step, the minimum over particles of

* the Courant condition ``dt = C_cfl H_i / v_sig,i`` (H the kernel support, v_sig the Monaghan
  signal velocity, gas only), and
* the acceleration condition ``dt = sqrt(2 eta_grav eps / |a_i|)`` (the one SWIFT and Gadget use,
  with eps the Plummer-equivalent softening),

capped at ``dt_max``. A step is: kick by dt/2 with the old accelerations, drift by dt, solve the
SPH densities at the new positions (h clamped at h_min, :mod:`snapcheck.synth.hydro`), compute
the new accelerations (viscosity with the predicted velocities), kick by dt/2.

Star formation (optional; Ploeckinger et al. 2023, eq. 14): after each step, a gas particle with
``n_H > sf_nH_threshold`` and ``T < sf_T_max`` turns into a star with probability
``1 - exp(-e_sf dt / t_ff,N)``, ``t_ff,N = sqrt(3 pi / (32 G rho))`` (eq. A10); with
``sf_criterion="jeans"`` only if also its softened Jeans length is below its kernel support
(:func:`softened_jeans_length`). Stars feel and exert gravity only.

Conservation (tests/synth/test_synth_integrator.py): momentum to round-off (1e-12 of the sum of
|m v|) with gravity, pressure and viscosity; energy (kinetic + softened potential + the
barotropic sum_i m_i u(rho_i)) to 0.2 % over ~1.3 free-fall times for gravity only (measured
3e-4) and to 0.5 % for inviscid SPH with the h_min clamp active (measured 1e-5). Viscosity
dissipates energy by design (isothermal gas radiates it away).

Internal units: pc, Msun, Myr, K. :class:`Particles` holds plain float64 arrays in those units.

References
----------
Ploeckinger S., Nobels F. S. J., Schaller M., Schaye J., 2023, MNRAS, 528, 2930.
Springel V., 2005, MNRAS, 364, 1105 (KDK leapfrog and the acceleration time-step criterion).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from ..criteria import softened_jeans_ratio
from ..errors import InvalidParameterError
from ..sph.kernels import get_kernel
from ..units import DEFAULT_ETA, G_INTERNAL, M_H_MSUN, MU, PC_CM, X_H, k_B
from . import gravity, hydro

__all__ = ["Particles", "RunParameters", "Integrator", "evolve", "update_gas_density", "isothermal_cs2",
           "jeans_length", "softened_jeans_length", "SF_CRITERIA"]

SF_CRITERIA = ("threshold", "jeans")
"""Star-formation criteria of :class:`RunParameters`: the paper's thresholds, or those and Jeans instability."""

_K_B_MSUN_PC2_MYR2 = float(k_B.to("Msun*pc**2/(Myr**2*K)"))


def isothermal_cs2(T, mu=MU):
    """Isothermal sound speed squared ``k_B T / (mu m_H)`` in (pc/Myr)^2 for T in K."""
    return _K_B_MSUN_PC2_MYR2 * float(T) / (mu * M_H_MSUN)


def jeans_length(rho, eos):
    """Newtonian Jeans length of gas on a barotropic equation of state, pc (Ploeckinger et al. 2023, eq. A9-A14).

    ``lambda_J,N = c t_ff,N`` with ``t_ff,N = sqrt(3 pi / (32 G rho))`` and the sound speed of the
    equation of state, ``c^2 = dP / drho = c_s^2 [1 + gamma_b (rho / rho_c)^(gamma_b - 1)]``. With a
    stiffening of index ``gamma_b = 2`` it tends to a constant above rho_c (52 pc for 100 K and
    rho_c at n_H = 1 cm^-3).

    Parameters
    ----------
    rho : numpy.ndarray, Msun/pc^3
    eos : snapcheck.synth.hydro.EquationOfState

    Examples
    --------
    >>> eos = hydro.EquationOfState(isothermal_cs2(10.0))      # 10 K, isothermal
    >>> rho = 100 * M_H_MSUN / X_H * PC_CM**3                  # n_H = 100 cm^-3
    >>> round(float(jeans_length(rho, eos)) * (5 / 3) ** 0.5, 1)    # the paper's 1.5 pc (its c_s has gamma = 5/3)
    1.5
    """
    rho = np.asarray(rho, dtype=float)
    c2 = np.full_like(rho, eos.cs2)
    if eos.rho_c > 0:
        c2 = eos.cs2 * (1.0 + eos.gamma_b * (rho / eos.rho_c) ** (eos.gamma_b - 1.0))
    return np.sqrt(c2 * 3.0 * np.pi / (32.0 * G_INTERNAL * rho))


def softened_jeans_length(rho, eos, softening, gravity_kernel="wendland_c2"):
    """Softened Jeans length lambda_J,s of gas on a barotropic equation of state, pc (eq. A18-A37, sec. 3.2).

    :func:`jeans_length` times :func:`snapcheck.criteria.softened_jeans_ratio` (exact free fall) at
    ``epsilon / lambda_J,N``; ``softening`` is the Plummer-equivalent epsilon in pc.
    """
    lam = jeans_length(rho, eos)
    return lam * softened_jeans_ratio(float(softening) / lam, gravity_kernel, "exact")


@dataclass
class Particles:
    """Gas and star particles in the internal units (pc, pc/Myr, Msun, Myr).

    Attributes
    ----------
    positions : numpy.ndarray, shape (N, 3), pc
    velocities : numpy.ndarray, shape (N, 3), pc/Myr
    masses : numpy.ndarray, shape (N,), Msun
    is_gas : numpy.ndarray of bool, shape (N,)
        True for gas, False for stars.
    particle_ids : numpy.ndarray of int64, shape (N,)
    birth_times : numpy.ndarray, shape (N,), Myr
        Formation time of stars formed in the run; NaN for gas and for stars of the ICs.
    smoothing_lengths, densities : numpy.ndarray, shape (N,), pc and Msun/pc^3
        SWIFT h and SPH density of the gas at ``time`` (NaN for stars), filled by the integrator.
    at_h_min : numpy.ndarray of bool, shape (N,)
    time : float, Myr
    """

    positions: np.ndarray
    velocities: np.ndarray
    masses: np.ndarray
    is_gas: np.ndarray
    particle_ids: np.ndarray = None
    birth_times: np.ndarray = None
    smoothing_lengths: np.ndarray = None
    densities: np.ndarray = None
    at_h_min: np.ndarray = None
    time: float = 0.0

    def __post_init__(self):
        self.positions = np.array(self.positions, dtype=np.float64).reshape(-1, 3)
        n = len(self.positions)
        self.velocities = np.array(self.velocities, dtype=np.float64).reshape(n, 3)
        self.masses = np.array(np.broadcast_to(self.masses, (n,)), dtype=np.float64)
        self.is_gas = np.array(np.broadcast_to(self.is_gas, (n,)), dtype=bool)
        if self.particle_ids is None:
            self.particle_ids = np.arange(1, n + 1, dtype=np.int64)
        if self.birth_times is None:
            self.birth_times = np.full(n, np.nan)
        for name in ("smoothing_lengths", "densities"):
            if getattr(self, name) is None:
                setattr(self, name, np.full(n, np.nan))
        if self.at_h_min is None:
            self.at_h_min = np.zeros(n, dtype=bool)
        if not np.all(np.isfinite(self.positions)) or not np.all(np.isfinite(self.velocities)):
            raise InvalidParameterError("positions/velocities", "non-finite", "must be finite")
        if np.any(self.masses < 0):
            raise InvalidParameterError("masses", "negative", "must be >= 0")

    def __len__(self):
        return len(self.positions)

    def copy(self) -> "Particles":
        """A deep copy."""
        return Particles(**{k: (np.copy(v) if isinstance(v, np.ndarray) else v)
                            for k, v in self.__dict__.items()})


@dataclass(frozen=True)
class RunParameters:
    """Numerical and physical parameters of a run (internal units).

    Attributes
    ----------
    softening : float, pc
        Plummer-equivalent gravitational softening epsilon (constant, physical).
    gravity_kernel : str
        ``"wendland_c2"`` (H = 3 eps, as SWIFT) or ``"plummer"``.
    h_min : float, pc
        Minimum SWIFT smoothing length; SWIFT's ``h_min_ratio`` is ``h_min / (3 eps / gamma_k)``.
    eta : float
        Resolution eta of the h-rho solve.
    kernel : str
        SPH kernel.
    temperature : float, K
        Gas temperature of the isothermal equation of state (mu = 1.28).
    rho_c : float, Msun/pc^3
        Barotropic stiffening density; 0 for isothermal gas.
    gamma_b : float
        Barotropic index above rho_c.
    alpha_visc : float
        Artificial viscosity alpha (0 switches viscosity off).
    cfl : float
        Courant factor on the kernel support.
    eta_grav : float
        Acceleration time-step factor.
    dt_max, dt_min : float, Myr
        Bounds on the time step.
    hydro : bool
        False: gas feels gravity only (pressure-less, e.g. the free-fall test).
    star_formation : bool
    sf_efficiency : float
        e_sf of eq. 14 (0.0032 = 0.32 %, the paper's fiducial value).
    sf_nH_threshold : float, cm^-3
    sf_T_max : float, K
    sf_criterion : {"threshold", "jeans"}
        ``"threshold"``: the paper's n_H and T thresholds only. ``"jeans"``: in addition the gas must be
        unstable below its own kernel support, ``lambda_J,s < H`` (:func:`softened_jeans_length` at
        the particle's SPH density and pressure; the paper's condition for sub-kernel collapse, sec. 3.2).
    seed : int
        Seed of the star-formation random numbers.
    """

    softening: float
    gravity_kernel: str = "wendland_c2"
    h_min: float = 0.0
    eta: float = DEFAULT_ETA
    kernel: str = "wendland_c2"
    temperature: float = 100.0
    rho_c: float = 0.0
    gamma_b: float = 5.0 / 3.0
    alpha_visc: float = 1.0
    cfl: float = 0.15
    eta_grav: float = 0.025
    dt_max: float = 1.0
    dt_min: float = 1e-6
    hydro: bool = True
    star_formation: bool = False
    sf_efficiency: float = 0.0032
    sf_nH_threshold: float = 0.1
    sf_T_max: float = 1000.0
    sf_criterion: str = "threshold"
    seed: int = 0

    def __post_init__(self):
        for name in ("softening", "dt_max", "dt_min", "cfl", "eta_grav", "eta"):
            value = getattr(self, name)
            if not (np.isfinite(value) and value > 0):
                raise InvalidParameterError(name, value, "must be positive and finite")
        if self.h_min < 0:
            raise InvalidParameterError("h_min", self.h_min, "must be >= 0")
        if self.temperature < 0:
            raise InvalidParameterError("temperature", self.temperature, "must be >= 0 K")
        gravity.softening_id(self.gravity_kernel)
        if self.sf_criterion not in SF_CRITERIA:
            raise InvalidParameterError("sf_criterion", self.sf_criterion, f"must be one of {', '.join(SF_CRITERIA)}")

    @property
    def eos(self) -> hydro.EquationOfState:
        """The gas equation of state."""
        return hydro.EquationOfState(isothermal_cs2(self.temperature), self.rho_c, self.gamma_b)


@dataclass
class EnergyReport:
    """Energies of the system, Msun pc^2 / Myr^2."""

    kinetic: float
    potential: float
    thermal: float

    @property
    def total(self) -> float:
        """Kinetic + potential + thermal (barotropic) energy."""
        return self.kinetic + self.potential + self.thermal


@dataclass
class Integrator:
    """A KDK leapfrog run over :class:`Particles` with :class:`RunParameters`.

    Examples
    --------
    >>> import numpy as np
    >>> p = Particles(np.array([[0., 0, 0], [100., 0, 0]]), np.zeros((2, 3)), 1e6, False)
    >>> run = Integrator(p, RunParameters(softening=10.0))
    >>> run.run(1.0)
    >>> bool(p.positions[1, 0] < 100.0)
    True
    """

    particles: Particles
    params: RunParameters
    steps: int = 0
    _acc: np.ndarray = field(default=None, repr=False)
    _vsig: np.ndarray = field(default=None, repr=False)
    _rng: np.random.Generator = field(default=None, repr=False)

    def __post_init__(self):
        self._rng = np.random.default_rng(self.params.seed)
        self._compute_accelerations(self.particles.velocities)

    # -- forces ------------------------------------------------------------------------------
    def _compute_accelerations(self, vel):
        p, prm = self.particles, self.params
        acc = gravity.accelerations(p.positions, p.masses, prm.softening, prm.gravity_kernel)
        vsig = np.zeros(len(p))
        gas = np.flatnonzero(p.is_gas)
        if gas.size:
            state = update_gas_density(p, prm)
            if prm.hydro:
                ah, vs = hydro.hydro_accelerations(p.positions[gas], vel[gas], p.masses[gas], state, prm.eos,
                                                   kernel=prm.kernel, alpha=prm.alpha_visc)
                acc[gas] += ah
                vsig[gas] = vs
            self._supports = state.supports
        self._acc, self._vsig = acc, vsig

    def time_step(self) -> float:
        """The global time step (Myr) from the Courant and acceleration conditions."""
        p, prm = self.particles, self.params
        dt = prm.dt_max
        amax = float(np.max(np.linalg.norm(self._acc, axis=1))) if len(p) else 0.0
        if amax > 0:
            dt = min(dt, np.sqrt(2.0 * prm.eta_grav * prm.softening / amax))
        gas = p.is_gas
        if prm.hydro and gas.any():
            vs = self._vsig[gas]
            ok = vs > 0
            if ok.any():
                dt = min(dt, prm.cfl * float(np.min(self._supports[ok] / vs[ok])))
        return max(dt, prm.dt_min)

    # -- stepping ----------------------------------------------------------------------------
    def step(self, dt: float | None = None) -> float:
        """Advance by one KDK step; return the step taken (Myr)."""
        p = self.particles
        if dt is None:
            dt = self.time_step()
        p.velocities += 0.5 * dt * self._acc
        p.positions += dt * p.velocities
        predicted = p.velocities + 0.5 * dt * self._acc
        self._compute_accelerations(predicted)
        p.velocities += 0.5 * dt * self._acc
        p.time += dt
        self.steps += 1
        if self.params.star_formation:
            self._form_stars(dt)
        return dt

    def run(self, t_end: float, *, progress: bool = False, callback=None) -> None:
        """Integrate until ``time == t_end`` (Myr); ``callback(integrator)`` after every step."""
        p = self.particles
        bar = None
        if progress:
            from tqdm import tqdm

            bar = tqdm(total=round(t_end - p.time, 3), unit="Myr", leave=False,
                       bar_format="{l_bar}{bar}| {n:.1f}/{total:.1f} Myr [{elapsed}<{remaining}]")
        try:
            while p.time < t_end * (1 - 1e-12):
                dt = min(self.time_step(), t_end - p.time)
                self.step(dt)
                if bar is not None:
                    bar.update(round(dt, 6))
                if callback is not None:
                    callback(self)
        finally:
            if bar is not None:
                bar.close()

    # -- star formation ----------------------------------------------------------------------
    def _form_stars(self, dt):
        p, prm = self.particles, self.params
        if prm.temperature >= prm.sf_T_max:
            return
        gas = np.flatnonzero(p.is_gas)
        nH = p.densities[gas] * X_H / M_H_MSUN / PC_CM**3
        cand = gas[nH > prm.sf_nH_threshold]
        if prm.sf_criterion == "jeans" and cand.size:
            support = get_kernel(prm.kernel).support(p.smoothing_lengths[cand])
            lam = softened_jeans_length(p.densities[cand], prm.eos, prm.softening, prm.gravity_kernel)
            cand = cand[lam < support]
        if cand.size == 0:
            return
        t_ff = np.sqrt(3.0 * np.pi / (32.0 * G_INTERNAL * p.densities[cand]))
        prob = 1.0 - np.exp(-prm.sf_efficiency * dt / t_ff)
        new = cand[self._rng.random(cand.size) < prob]
        if new.size:
            p.is_gas[new] = False
            p.birth_times[new] = p.time
            p.smoothing_lengths[new] = np.nan
            p.densities[new] = np.nan
            p.at_h_min[new] = False
            self._compute_accelerations(p.velocities)

    # -- diagnostics -------------------------------------------------------------------------
    def energies(self) -> EnergyReport:
        """Kinetic, softened potential and barotropic thermal energy (Msun pc^2 / Myr^2)."""
        p, prm = self.particles, self.params
        kin = 0.5 * float(np.sum(p.masses * np.sum(p.velocities**2, axis=1)))
        pot = gravity.potential_energy(p.positions, p.masses, prm.softening, prm.gravity_kernel)
        th = hydro.thermal_energy(p.masses[p.is_gas], p.densities[p.is_gas], prm.eos) if prm.hydro else 0.0
        return EnergyReport(kin, pot, th)


def update_gas_density(particles: Particles, params: RunParameters) -> hydro.DensityState:
    """Solve the SPH densities of the gas of ``particles`` (h clamped at h_min) and store them in place.

    Returns
    -------
    hydro.DensityState
        Of the gas particles, in the order of ``np.flatnonzero(particles.is_gas)``.
    """
    p = particles
    gas = np.flatnonzero(p.is_gas)
    guess = p.smoothing_lengths[gas]
    guess = guess if guess.size and np.all(np.isfinite(guess)) else None
    state = hydro.solve_density(p.positions[gas], p.masses[gas], h_min=params.h_min, eta=params.eta,
                                kernel=params.kernel, h_guess=guess)
    p.smoothing_lengths[gas] = state.smoothing_lengths
    p.densities[gas] = state.densities
    p.at_h_min[gas] = state.at_h_min
    return state


def evolve(particles: Particles, params: RunParameters, t_end: float, *, progress: bool = False) -> Integrator:
    """Evolve ``particles`` in place to ``t_end`` (Myr) and return the :class:`Integrator`."""
    run = Integrator(particles, params)
    run.run(t_end, progress=progress)
    return run
