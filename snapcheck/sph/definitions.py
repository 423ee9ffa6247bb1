"""Each simulation code's neighbour definition and default neighbour number (no numerical kernels).

The light half of :mod:`snapcheck.sph`: the readers ask it how a code counts neighbours without
loading the density solve (numba, scipy).
"""

from __future__ import annotations

from ..errors import InvalidParameterError

__all__ = ["definition_for_code"]

_DEFINITION_OF_CODE = {
    "SWIFT": ("swift", None),
    "Gadget-2": ("gadget", 64), "Gadget-3": ("gadget", 64), "Gadget-4": ("gadget", 64),
    "EAGLE": ("gadget", 58), "GIZMO": ("gadget", 32), "Arepo": ("gadget", 64),
}


def definition_for_code(code: str) -> tuple[str, float | None]:
    """Neighbour definition and default N_ngb of a simulation code.

    SWIFT uses its unweighted number (``"swift"``; N_ngb from eta). Gadget-2/3/4 and the codes built
    on them use the mass-weighted number with the particle's own mass (``"gadget"``): EAGLE (a
    Gadget-3 derivative with Wendland C2, 58 neighbours by default, Schaye et al. 2015), GIZMO
    (32 by default) and Arepo (whose SPH-like estimates use DesNumNgb, 64 by default). For equal
    masses the two definitions coincide. ``snap.parameters["DesNumNgb"]`` overrides the default.

    Examples
    --------
    >>> definition_for_code("Gadget-4")
    ('gadget', 64)
    >>> definition_for_code("SWIFT")
    ('swift', None)
    """
    try:
        return _DEFINITION_OF_CODE[code]
    except KeyError:
        for key, value in _DEFINITION_OF_CODE.items():
            if str(code).lower().startswith(key.lower().split("-")[0]):
                return value
        raise InvalidParameterError("code", code, f"no neighbour definition known; known codes: "
                                    f"{', '.join(_DEFINITION_OF_CODE)}") from None
