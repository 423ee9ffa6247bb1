"""SPH kernels and the kd-tree density recomputation (h_min -> 0)."""

from .kernels import KERNELS, Kernel, get_kernel, support_from_stored

__all__ = ["KERNELS", "Kernel", "get_kernel", "support_from_stored"]
