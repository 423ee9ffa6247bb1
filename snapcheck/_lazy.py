"""Names of a package imported from their modules on first use (PEP 562), for the packages that stay light.

:mod:`snapcheck.sph` and :mod:`snapcheck.criteria` list where each public name lives; reading a
snapshot's metadata then loads neither numba nor scipy.
"""

from __future__ import annotations

import importlib
import sys

__all__ = ["lazy_names"]


def lazy_names(package: str, homes: dict, public) -> tuple:
    """``(__getattr__, __dir__)`` for ``package``: ``homes`` maps a public name to its module (``".kernels"``).

    A name is imported on its first use and then kept in the package's namespace.

    Examples
    --------
    >>> import snapcheck.sph
    >>> snapcheck.sph.get_kernel("wendland_c2").gamma_k  # imports snapcheck.sph.kernels, not the solve
    1.936492
    >>> "get_kernel" in vars(snapcheck.sph)  # kept: the next use is a plain attribute
    True
    """
    namespace = vars(sys.modules[package])

    def __getattr__(name: str):
        if name in homes:
            value = getattr(importlib.import_module(homes[name], package), name)
            namespace[name] = value
            return value
        raise AttributeError(f"module {package!r} has no attribute {name!r}")

    def __dir__():
        return sorted(set(namespace) | set(public))

    return __getattr__, __dir__
