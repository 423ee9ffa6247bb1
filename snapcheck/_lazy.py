"""Names of a package imported from their modules on first use (PEP 562), for the packages that stay light.

:mod:`snapcheck.sph` and :mod:`snapcheck.criteria` list where each public name lives; reading a
snapshot's metadata then loads neither numba nor scipy.
"""

from __future__ import annotations

import importlib
import sys

__all__ = ["lazy_names", "lazy_module"]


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


class _LazyModule:
    """A module imported on the first attribute asked of it."""

    __slots__ = ("_name",)

    def __init__(self, name: str):
        self._name = name

    def __getattr__(self, attr: str):
        return getattr(importlib.import_module(self._name), attr)

    def __repr__(self) -> str:
        return f"<lazy module {self._name!r}>"


def lazy_module(name: str):
    """Module ``name``, imported on first use: for unyt (~0.5 s, sympy) in modules that the readers import.

    Opening a snapshot and ``snapcheck info`` then run without it; the first ``unyt.unyt_array``
    asked for imports it.

    Examples
    --------
    >>> fractions = lazy_module("fractions")
    >>> fractions.Fraction(3, 6)
    Fraction(1, 2)
    """
    return _LazyModule(name)
