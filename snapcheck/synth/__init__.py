"""Built-in integrator and synthetic snapshots (softened gravity, SPH with h_min, star formation).

snapcheck can be tested and demonstrated without anyone's simulation: :mod:`snapcheck.synth`
evolves gas (and star) particles with a kick-drift-kick leapfrog, exact direct-sum gravity with
Plummer or Wendland C2 softening, and SPH with SWIFT's h-rho solve and an enforced h_min, and
writes SWIFT-like or Gadget-4-like snapshots through :mod:`snapcheck.io.write`.

Modules
    gravity      direct-sum softened gravity (numba)
    hydro        SPH density with the h_min clamp, pressure and viscosity forces (numba)
    integrator   Particles, RunParameters, Integrator (KDK leapfrog, time steps, star formation)
    setups       Fig. 2 construction, free-fall test, clumpy cloud
    run          synthesise a run of a setup and write it as a snapshot
"""

from .integrator import Integrator, Particles, RunParameters, evolve
from .setups import SETUPS, clumpy_cloud, fig2_particles, free_fall_sphere, measure_free_fall

__all__ = [
    "Particles",
    "RunParameters",
    "Integrator",
    "evolve",
    "SETUPS",
    "clumpy_cloud",
    "fig2_particles",
    "free_fall_sphere",
    "measure_free_fall",
]
