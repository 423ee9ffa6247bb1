"""SPH kernels and the kd-tree density recomputation (h_min -> 0).

Kernels
    :class:`Kernel`, :data:`KERNELS`, :func:`get_kernel`, :func:`support_from_stored`
Density
    :func:`density` (arrays), :func:`recompute_density` (a snapshot), :func:`kernel_density`
    (a kernel sum at given h), :class:`DensityResult`,
    :func:`definition_for_code`, :func:`density_settings` (a snapshot's own solve configuration)
Compilation
    :func:`kernels_cached`: whether numba's cache already holds the kernels of an audit
"""

from ._cache_status import kernels_cached, register_kernels  # noqa: F401 - register_kernels: for snapcheck.clumps
from ._density import (
    DensityConvergenceWarning,
    DensityResult,
    definition_for_code,
    density,
    density_settings,
    kernel_density,
    recompute_density,
)
from .kernels import KERNELS, Kernel, get_kernel, support_from_stored

__all__ = [
    # kernels
    "KERNELS", "Kernel", "get_kernel", "support_from_stored",
    # density
    "density", "kernel_density", "recompute_density", "DensityResult", "DensityConvergenceWarning",
    "definition_for_code", "density_settings",
    # compilation
    "kernels_cached",
]
