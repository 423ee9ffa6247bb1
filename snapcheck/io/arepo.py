"""AREPO's own conventions, as its source defines them (public AREPO, ``dnelson86/arepo`` at 1a40bb8).

AREPO is a moving Voronoi mesh (Weinberger, Springel & Pakmor 2020): a cell's ``Density`` is its
mass over its volume, there is no SPH smoothing length and no minimum one, and ``DesNumNgb``
only seeds the initial neighbour search (``src/init/density.c`` L275; subfind's density
estimate, ``src/subfind/subfind_density.c`` L307). Its snapshots carry ``/Config`` (every
compile option) and ``/Parameters`` (every run-time parameter).

- **Periodicity.** AREPO has no ``PERIODIC`` option. Gravity and the FoF distance are periodic
  unless ``GRAVITY_NOT_PERIODIC`` (``src/main/allvars.h`` L615-L623), and ``PeriodicBoundariesOn``
  must match it, or the run stops (``src/io/parameters.c`` L752-L766). The mesh (the gas
  neighbours) is periodic along every axis without ``REFLECTIVE_X/Y/Z`` (allvars.h L625-L652),
  so a run with ``GRAVITY_NOT_PERIODIC`` still wraps its gas. snapcheck's ``periodic`` is the
  gravity/FoF one (what its clump finder and any distance between cells use); the source says
  what the mesh does.
- **Softening.** ``set_softenings`` (``src/gravity/grav_softening.c`` L55-L94): the
  Plummer-equivalent ``SofteningTable`` is ``SofteningComovingType<n>``, limited in comoving runs
  by ``SofteningMaxPhysType<n> / a``, for type ``n = SofteningTypeOfPartType0``; the gravity
  kernel support is ``ForceSoftening = 2.8 SofteningTable`` (L93). With
  ``ADAPTIVE_HYDRO_SOFTENING`` the gas cells instead take a table entry
  ``MinimumComovingHydroSoftening x AdaptiveHydroSofteningSpacing^k``, k = 0..63 (L73-L75,
  ``NSOFTTYPES_HYDRO`` = 64, allvars.h L88-L92), the one whose support 2.8 x entry is nearest
  (in log) to ``GasSoftFactor`` x the cell radius (L106-L117, ``get_softeningtype_for_hydro_cell``).
  The Plummer-equivalent softening in effect is then about ``GasSoftFactor r_cell / 2.8``; the
  ``MinimumComovingHydroSoftening`` is only its floor. :func:`adaptive_softening` computes it
  per cell exactly as that function does.
- **Cell radius** ``r_cell = (3 V / 4 pi)^(1/3)`` with ``V = m / rho`` (``get_cell_radius``,
  ``src/mesh/voronoi/voronoi.c`` L974): the mesh's resolution scale, which snapcheck uses where
  the paper's criteria use the kernel support l_smooth (see :data:`CELL_RADIUS_ETA_NOTE`).
- ``HYDROGEN_MASSFRAC`` = 0.76 (allvars.h L414).
"""

from __future__ import annotations

import math

import numpy as np

from ..errors import CorruptDataError
from . import checks

__all__ = ["periodicity", "adaptive_softening", "adaptive_softening_parameters", "eta_of_cell_radius",
           "NSOFTTYPES_HYDRO", "FORCE_SOFTENING_PER_EPS", "CELL_RADIUS_ETA_NOTE", "DESNUMNGB_NOTE"]

NSOFTTYPES_HYDRO = 64
"""Entries of AREPO's adaptive hydro softening table (``src/main/allvars.h`` L88-L92)."""

FORCE_SOFTENING_PER_EPS = 2.8
"""AREPO's gravity kernel support per Plummer-equivalent softening (``grav_softening.c`` L93)."""

CELL_RADIUS_ETA_NOTE = ("moving mesh: no smoothing length; the cell radius (3 m / 4 pi rho)^(1/3) (AREPO "
                        "get_cell_radius, voronoi.c L974) stands for the kernel support l_smooth of the paper's "
                        "criteria, i.e. eta = (3 / 4 pi)^(1/3) / gamma_k")
DESNUMNGB_NOTE = "AREPO's DesNumNgb only seeds its initial neighbour search (src/init/density.c L275): not used"


def eta_of_cell_radius(gamma_k: float) -> float:
    """The eta that makes snapcheck's l_smooth = gamma_k eta (m / rho)^(1/3) the cell radius (3 m / 4 pi rho)^(1/3).

    Examples
    --------
    >>> round(eta_of_cell_radius(1.825742), 4)   # cubic spline: (3 / 4 pi)^(1/3) / 1.825742
    0.3398
    """
    return (3.0 / (4.0 * math.pi)) ** (1.0 / 3.0) / gamma_k


def periodicity(filename, config: dict, params: dict, has_box: bool) -> tuple[bool, str]:
    """(gravity/FoF periodic, source) of an AREPO run; the source also says whether the mesh wraps."""
    reflective = sorted(k for k in config if str(k).startswith("REFLECTIVE_"))
    mesh = ("mesh reflective along " + ", ".join(k.removeprefix("REFLECTIVE_") for k in reflective)
            if reflective else "the gas mesh wraps (no REFLECTIVE_*)")
    flag = params.get("PeriodicBoundariesOn")
    flag = None if flag is None else checks.number(filename, "/Parameters PeriodicBoundariesOn", flag, integer=True)
    if config:
        periodic = "GRAVITY_NOT_PERIODIC" not in config
        text = ("Config has no GRAVITY_NOT_PERIODIC" if periodic else "Config GRAVITY_NOT_PERIODIC")
        if flag is not None:
            if bool(flag) != periodic:
                raise CorruptDataError(filename, f"/Parameters PeriodicBoundariesOn = {flag} contradicts /Config "
                                       "(AREPO refuses that combination, src/io/parameters.c L752-L766)")
            text += f", Parameters PeriodicBoundariesOn = {flag}"
        return periodic, f"{text}: gravity and FoF {'periodic' if periodic else 'open'}; {mesh}"
    if flag is not None:
        return bool(flag), f"Parameters PeriodicBoundariesOn = {flag} (no /Config group)"
    return has_box, "assumed from Header/BoxSize > 0 (no /Config, no PeriodicBoundariesOn)"


def adaptive_softening_parameters(filename, params: dict, where: str = "/Parameters") -> dict | None:
    """``MinimumComovingHydroSoftening``, ``AdaptiveHydroSofteningSpacing``, ``GasSoftFactor`` (code units), or None."""
    keys = ("MinimumComovingHydroSoftening", "AdaptiveHydroSofteningSpacing", "GasSoftFactor")
    if not all(k in params for k in keys):
        return None
    out = {k: checks.positive_number(filename, f"{where} {k}", params[k]) for k in keys}
    if out["AdaptiveHydroSofteningSpacing"] < 1:
        raise CorruptDataError(filename, f"{where} AdaptiveHydroSofteningSpacing = "
                               f"{out['AdaptiveHydroSofteningSpacing']!r} < 1 (AREPO refuses it, grav_softening.c L77)")
    return out


def adaptive_softening(cell_radius, parameters: dict) -> np.ndarray:
    """The Plummer-equivalent softening AREPO gives each gas cell with ``ADAPTIVE_HYDRO_SOFTENING``.

    As ``get_softeningtype_for_hydro_cell`` (``src/gravity/grav_softening.c`` L106-L117): the
    table entry ``eps_0 s^k`` (eps_0 = ``MinimumComovingHydroSoftening``, s =
    ``AdaptiveHydroSofteningSpacing``) with ``k = int(0.5 + ln(GasSoftFactor r / (2.8 eps_0)) / ln s)``,
    0 where ``GasSoftFactor r <= 2.8 eps_0``, at most 63.

    Parameters
    ----------
    cell_radius : array_like
        ``(3 V / 4 pi)^(1/3)`` in the same (comoving code) length unit as the parameters.
    parameters : dict
        From :func:`adaptive_softening_parameters`.

    Returns
    -------
    numpy.ndarray
        Plummer-equivalent softening per cell, in the unit of ``cell_radius``.

    Examples
    --------
    >>> p = {"MinimumComovingHydroSoftening": 0.25, "AdaptiveHydroSofteningSpacing": 1.2, "GasSoftFactor": 2.5}
    >>> [round(float(v), 4) for v in adaptive_softening([0.1, 1.0, 100.0], p)]
    [0.25, 0.8958, 85.4555]
    """
    r = np.asarray(cell_radius, dtype=np.float64)
    eps0, spacing, factor = (parameters[k] for k in ("MinimumComovingHydroSoftening", "AdaptiveHydroSofteningSpacing",
                                                      "GasSoftFactor"))
    soft = factor * r
    support0 = FORCE_SOFTENING_PER_EPS * eps0
    with np.errstate(divide="ignore", invalid="ignore"):
        k = np.floor(0.5 + np.log(soft / support0) / math.log(spacing)) if spacing > 1 else np.zeros_like(r)
    k = np.where(soft <= support0, 0, np.clip(np.nan_to_num(k, nan=0.0, posinf=NSOFTTYPES_HYDRO - 1), 0,
                                              NSOFTTYPES_HYDRO - 1))
    return eps0 * spacing ** k
