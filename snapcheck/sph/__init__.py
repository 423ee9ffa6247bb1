"""SPH kernels and the kd-tree density recomputation (h_min -> 0).

The names below are imported on first use, so that reading a snapshot's metadata (which needs
the kernel table only) does not load numba and the compiled density solve.

Kernels
    :class:`Kernel`, :data:`KERNELS`, :func:`get_kernel`, :func:`support_from_stored`
Density
    :func:`density` (arrays), :func:`recompute_density` (a snapshot), :func:`kernel_density`
    (a kernel sum at given h), :class:`DensityResult`,
    :func:`definition_for_code`, :func:`density_settings` (a snapshot's own solve configuration)
"""

from .._lazy import lazy_names

_HOMES = {  # public name -> the module that defines it, imported on first use (PEP 562)
    **{name: "._density" for name in ("DensityConvergenceWarning", "DensityResult", "density",
                                       "density_settings", "kernel_density", "recompute_density")},
    "definition_for_code": ".definitions",
    **{name: ".kernels" for name in ("KERNELS", "Kernel", "get_kernel", "support_from_stored")},
}
__all__ = [
    # kernels
    "KERNELS", "Kernel", "get_kernel", "support_from_stored",
    # density
    "density", "kernel_density", "recompute_density", "DensityResult", "DensityConvergenceWarning",
    "definition_for_code", "density_settings",
]


__getattr__, __dir__ = lazy_names(__name__, _HOMES, __all__)
