"""SPH kernels in 3D, with each code's smoothing-length convention.

Every kernel is written on its compact support H: ``W(r, H) = norm / H**3 * f(q)`` with
``q = r / H`` in [0, 1) and ``W = 0`` for ``q >= 1``. SWIFT (following Dehnen & Aly 2012) stores
instead the smoothing length ``h`` defined from the kernel's standard deviation, with
``H = gamma_k * h``; Gadget-2/3/4, EAGLE and GIZMO store the support ``H`` itself under the name
"SmoothingLength". :func:`support_from_stored` converts either to ``H``.

Examples
--------
>>> k = get_kernel("wendland_c2")
>>> k.gamma_k
1.936492
>>> round(float(k.w(0.0, 1.0)), 6)          # 21 / (2 pi) at the centre of a unit support
3.342254

References
----------
Dehnen W., Aly H., 2012, MNRAS, 425, 1068 (kernel definitions, Table 1 values of gamma_k).
Monaghan J. J., Lattanzio J. C., 1985, A&A, 149, 135 (cubic spline).
Wendland H., 1995, Adv. Comput. Math., 4, 389 (Wendland functions).

Numba cores elsewhere in snapcheck call the jitted forms, keyed by :attr:`Kernel.kernel_id`:
:func:`jit_shape` (``f(q)``), :func:`jit_shape_and_dq` (``f`` and ``df/dq``) and
:func:`jit_kernel_sum` (the one kernel-sum loop, ``sum_j w_j f(r_j / H)`` and its derivative in ln H).
"""

from __future__ import annotations

import importlib
from dataclasses import dataclass
from typing import Callable

import numpy as np

from ..errors import InvalidParameterError

_JITTED = {"jit_kernel_sum": "kernel_sum", "jit_shape": "shape", "jit_shape_and_dq": "shape_and_dq"}
"""The numba forms, loaded from :mod:`snapcheck.sph._kernel_core` on first use (numba is not imported before)."""

__all__ = [
    "jit_kernel_sum",  # noqa: F822 - the numba forms, made by __getattr__ on first use
    "jit_shape",  # noqa: F822
    "jit_shape_and_dq",  # noqa: F822
    "Kernel",
    "KERNELS",
    "get_kernel",
    "support_from_stored",
    "STORED_H_CONVENTION",
]


def _cubic(q):
    q = np.asarray(q, dtype=float)
    inner = 1.0 - 6.0 * q**2 + 6.0 * q**3
    outer = 2.0 * np.clip(1.0 - q, 0.0, None) ** 3
    return np.where(q < 0.5, inner, outer)


def _cubic_dq(q):
    q = np.asarray(q, dtype=float)
    inner = -12.0 * q + 18.0 * q**2
    outer = -6.0 * np.clip(1.0 - q, 0.0, None) ** 2
    return np.where(q < 0.5, inner, outer)


def _quintic(q):
    q = np.asarray(q, dtype=float)
    return (np.clip(1.0 - q, 0.0, None) ** 5 - 6.0 * np.clip(2.0 / 3.0 - q, 0.0, None) ** 5
            + 15.0 * np.clip(1.0 / 3.0 - q, 0.0, None) ** 5)


def _quintic_dq(q):
    q = np.asarray(q, dtype=float)
    return -5.0 * (np.clip(1.0 - q, 0.0, None) ** 4 - 6.0 * np.clip(2.0 / 3.0 - q, 0.0, None) ** 4
                   + 15.0 * np.clip(1.0 / 3.0 - q, 0.0, None) ** 4)


def _wc2(q):
    q = np.asarray(q, dtype=float)
    return np.clip(1.0 - q, 0.0, None) ** 4 * (1.0 + 4.0 * q)


def _wc2_dq(q):
    q = np.asarray(q, dtype=float)
    return -20.0 * q * np.clip(1.0 - q, 0.0, None) ** 3


def _wc4(q):
    q = np.asarray(q, dtype=float)
    return np.clip(1.0 - q, 0.0, None) ** 6 * (1.0 + 6.0 * q + 35.0 / 3.0 * q**2)


def _wc4_dq(q):
    q = np.asarray(q, dtype=float)
    return -56.0 / 3.0 * q * (1.0 + 5.0 * q) * np.clip(1.0 - q, 0.0, None) ** 5


def _wc6(q):
    q = np.asarray(q, dtype=float)
    return np.clip(1.0 - q, 0.0, None) ** 8 * (1.0 + 8.0 * q + 25.0 * q**2 + 32.0 * q**3)


def _wc6_dq(q):
    q = np.asarray(q, dtype=float)
    return -22.0 * q * (1.0 + 7.0 * q + 16.0 * q**2) * np.clip(1.0 - q, 0.0, None) ** 7


@dataclass(frozen=True)
class Kernel:
    """A 3D SPH kernel on compact support.

    Attributes
    ----------
    name : str
        snapcheck's name (``"wendland_c2"``).
    kernel_id : int
        A small integer that numeric (numba) cores switch on.
    gamma_k : float
        Support divided by SWIFT's smoothing length, ``H = gamma_k h`` (Dehnen & Aly 2012, Table 1).
    norm : float
        3D normalisation: ``W(r, H) = norm / H**3 * f(r / H)``.
    shape : callable
        ``f(q)`` for q = r / H, vectorised, zero for q >= 1.
    shape_dq : callable
        ``df/dq``, vectorised.
    reference : str
    """

    name: str
    kernel_id: int
    gamma_k: float
    norm: float
    shape: Callable
    shape_dq: Callable
    reference: str

    def w(self, r, H):
        """Kernel value W(r, H) in 1/length^3 of the units of ``r`` and ``H`` (plain arrays)."""
        r = np.asarray(r, dtype=float)
        H = np.asarray(H, dtype=float)
        q = r / H
        return np.where(q < 1.0, self.norm * self.shape(np.minimum(q, 1.0)) / H**3, 0.0)

    def dw_dr(self, r, H):
        """Radial derivative dW/dr (plain arrays), zero outside the support."""
        r = np.asarray(r, dtype=float)
        H = np.asarray(H, dtype=float)
        q = r / H
        return np.where(q < 1.0, self.norm * self.shape_dq(np.minimum(q, 1.0)) / H**4, 0.0)

    def support(self, h):
        """Kernel support H from SWIFT's smoothing length h."""
        return self.gamma_k * np.asarray(h, dtype=float)

    def h_from_support(self, H):
        """SWIFT's smoothing length h from the kernel support H."""
        return np.asarray(H, dtype=float) / self.gamma_k


KERNELS: dict[str, Kernel] = {
    k.name: k
    for k in (
        Kernel("wendland_c2", 0, 1.936492, 21.0 / (2.0 * np.pi), _wc2, _wc2_dq,
               "Wendland (1995); Dehnen & Aly (2012); SWIFT and EAGLE default"),
        Kernel("cubic_spline", 1, 1.825742, 8.0 / np.pi, _cubic, _cubic_dq,
               "Monaghan & Lattanzio (1985); Gadget-2/3/4 default"),
        Kernel("quintic_spline", 2, 2.195775, 2187.0 / (40.0 * np.pi), _quintic, _quintic_dq,
               "Morris (1996) M6; Dehnen & Aly (2012)"),
        Kernel("wendland_c4", 3, 2.207940, 495.0 / (32.0 * np.pi), _wc4, _wc4_dq,
               "Wendland (1995); Dehnen & Aly (2012)"),
        Kernel("wendland_c6", 4, 2.449490, 1365.0 / (64.0 * np.pi), _wc6, _wc6_dq,
               "Wendland (1995); Dehnen & Aly (2012)"),
    )
}
"""Every kernel snapcheck knows, by name."""

_ALIASES = {
    "wendland c2": "wendland_c2", "wendlandc2": "wendland_c2", "wendland-c2": "wendland_c2", "c2": "wendland_c2",
    "cubic spline": "cubic_spline", "cubic": "cubic_spline", "cubic-spline": "cubic_spline", "m4": "cubic_spline",
    "quintic spline": "quintic_spline", "quintic": "quintic_spline", "m6": "quintic_spline",
    "wendland c4": "wendland_c4", "wendlandc4": "wendland_c4", "wendland-c4": "wendland_c4", "c4": "wendland_c4",
    "wendland c6": "wendland_c6", "wendlandc6": "wendland_c6", "wendland-c6": "wendland_c6", "c6": "wendland_c6",
}

STORED_H_CONVENTION = {
    "SWIFT": "h",
    "Gadget-2": "support",
    "Gadget-3": "support",
    "Gadget-4": "support",
    "EAGLE": "support",
    "GIZMO": "support",
    "Arepo": "support",
}
"""What each code stores as its smoothing length: SWIFT's h (H = gamma_k h) or the support H."""


def get_kernel(name: str | Kernel) -> Kernel:
    """Look a kernel up by name (case and spacing are forgiven: "Wendland C2" works).

    Raises
    ------
    InvalidParameterError
        For an unknown name; the message lists the known ones.
    """
    if isinstance(name, Kernel):
        return name
    key = str(name).strip().lower()
    key = _ALIASES.get(key, key).replace(" ", "_").replace("-", "_")
    try:
        return KERNELS[key]
    except KeyError:
        raise InvalidParameterError("kernel", name, f"unknown kernel; known: {', '.join(KERNELS)}") from None


def support_from_stored(stored, code: str, kernel: str | Kernel):
    """Kernel support H from a code's stored smoothing-length column (plain array, same unit).

    Parameters
    ----------
    stored : array_like
        The "SmoothingLength(s)" dataset, in any length unit.
    code : str
        A key of :data:`STORED_H_CONVENTION` ("SWIFT", "Gadget-4", ...).
    kernel : str or Kernel
        The kernel the run used.
    """
    convention = STORED_H_CONVENTION.get(code)
    if convention is None:
        raise InvalidParameterError("code", code, f"unknown code; known: {', '.join(STORED_H_CONVENTION)}")
    k = get_kernel(kernel)
    stored = np.asarray(stored, dtype=float)
    return k.support(stored) if convention == "h" else stored


def __getattr__(name: str):
    """The jitted kernel functions (:data:`_JITTED`), imported with numba on first use."""
    if name in _JITTED:
        value = getattr(importlib.import_module("._kernel_core", __package__), _JITTED[name])
        globals()[name] = value
        return value
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
