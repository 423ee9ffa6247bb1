"""GIZMO's own conventions, as its source defines them (``pfhopkins/gizmo-public`` at c70c760).

A GIZMO HDF5 snapshot has a ``/Header`` and particle groups only: no ``/Parameters`` and no
``/Config`` group. What the header does record (``io.c`` L4525-L4599):

- ``Kernel_Function_ID``: the compile-time ``KERNEL_FUNCTION`` (``kernel.h`` L10-L12: 3, the
  cubic spline, unless set). :data:`KERNELS` maps it to snapcheck's kernels. The density kernels
  are ``kernel_main`` (``kernel.h`` L225-L372) with the 3D norms of L52-L179. Labels and shapes
  differ for two IDs: kernel.h calls 4 the "quartic" and 5 the "quintic" spline, but the density
  shape of 4 is (1-u)^5 - 6(2/3-u)^5 + 15(1/3-u)^5 with norm 2187/(40 pi) (L70-L86, L244-L274),
  the M6 quintic (snapcheck's ``quintic_spline``), and that of 5 is the M5 quartic
  (1-u)^4 - 5(0.6-u)^4 + 10(0.2-u)^4 with norm 15625/(512 pi) (L88-L104, L276-L304), which
  snapcheck does not implement.
- ``Fixed_ForceSoftening_Keplerian_Kernel_Extent``: ``All.ForceSoftening[0..5]``, the support of
  each type's gravity kernel in comoving code units, ``eps / KERNEL_FAC_FROM_FORCESOFT_TO_PLUMMER``
  (``gravity/gravtree.c`` L754-L779, ``set_softenings``), where ``KERNEL_FAC_FROM_FORCESOFT_TO_PLUMMER
  = -1 / kernel_gravity(0, 1, 1, -1)`` (``kernel.h`` L709): the kernel's central potential in
  units of G M / H (L402-L700, ``mode == -1``). So eps = extent / :func:`plummer_support_factor`,
  2.8 for the cubic spline and 3.0 for Wendland C2. In comoving runs the comoving softening is
  already limited by ``Softening_Type0_MaxPhysLimit / a`` there.
- ``Effective_Kernel_NeighborNumber``: ``All.DesNumNgb``. GIZMO counts neighbours unweighted,
  N = (4 pi / 3) H^3 sum_j W(r_ij, H) (``hydro/density.c`` L289 ``out.Ngb += kernel.wk``, L518).

What it does not record: ``MinGasHsmlFractional``, hence the minimum kernel size
``All.MinHsml = max(MinGasHsmlFractional, 5e-4) x ForceSoftening[0]`` (``gravtree.c`` L775-L778,
``EPSILON_FOR_TREERND_SUBNODE_SPLITTING`` = 1e-4 in ``allvars.h`` L1047; the clamp is
``hydro/density.c`` L619, L682-L693, L843), whether the box is periodic (``BOX_PERIODIC``, a
compile option; with it ``io.c`` L227-L233 wraps every written position into the box) and
whether gas softening is adaptive (``ADAPTIVE_GRAVSOFT_FORGAS``: the softening is then the gas
kernel support, ``proto.h`` L142-L148). These come from the run's parameter file and Config.sh
when the user gives them (:mod:`snapcheck.io.run_files`), else from the data where it shows them
(the clamp, :mod:`snapcheck.io.clamp`), else they are reported as unknown.
"""

from __future__ import annotations

import math

import numpy as np

from ..errors import CorruptDataError
from . import checks

__all__ = ["KERNELS", "kernel_of_id", "plummer_support_factor", "softening_from_header", "neighbours_from_header",
           "min_hsml_from_parameters", "periodicity", "adaptive_gravsoft", "PARAMETER_ALIASES",
           "MIN_HSML_FLOOR_FRACTION"]

KERNELS = {
    1: (None, "linear ramp", 2.0),
    2: (None, "quadratic peak", 2.5),
    3: ("cubic_spline", "cubic spline (GIZMO's default)", 2.8),
    4: ("quintic_spline", "the M6 quintic spline (kernel.h's 'quartic', L70-L86, L244-L274)", 8393.0 / 2688.0),
    5: (None, "the M5 quartic spline (kernel.h's 'quintic', L88-L104, L276-L304)", 956.0 / 280.0),
    6: ("wendland_c2", "Wendland C2", 3.0),
    7: ("wendland_c4", "Wendland C4", 55.0 / 16.0),
    8: (None, "two-part quadratic (KERNEL_U0)", None),
    9: ("wendland_c6", "Wendland C6", 245.0 / 16.0),
}
"""``Kernel_Function_ID`` -> (snapcheck kernel or None, what GIZMO computes, support per Plummer eps).

The last column is ``-kernel_gravity(0, 1, 1, -1)`` as GIZMO's ``kernel.h`` writes it (L462,
L503, L556, L601, L629, L682; L408 and L432 for 1 and 2), which is what converts the header's
``Fixed_ForceSoftening_Keplerian_Kernel_Extent`` back to the Plummer-equivalent softening of the
parameter file. For 4, 5 and 9 it is not the central potential of the density kernel (the
gravity kernels of 4 and 5 follow the labels, and that of 9 is 4 x the Wendland C6 value
245/64), but it is the factor GIZMO itself applied, so dividing by it returns the run's
``Softening_Type0``. ID 8 depends on ``KERNEL_U0``, which the file does not record.
"""

MIN_HSML_FLOOR_FRACTION = 5.0e-4
"""GIZMO's floor on MinHsml with self-gravity: 5 ``EPSILON_FOR_TREERND_SUBNODE_SPLITTING`` (1e-4)
times ``ForceSoftening[0]`` (``gravity/gravtree.c`` L777-L778, ``allvars.h`` L1047)."""

PARAMETER_ALIASES = {
    "MinGasHsmlFractional": ("MinGasHsmlFractional", "Minimum_Gas_KernelSize_RelativetoSoftening"),
    "DesNumNgb": ("DesNumNgb", "Effective_Kernel_NeighborNumber"),
    "SofteningGas": ("SofteningGas", "Softening_Type0"),
    "SofteningGasMaxPhys": ("SofteningGasMaxPhys", "Softening_Type0_MaxPhysLimit"),
    "ComovingIntegrationOn": ("ComovingIntegrationOn", "Cosmological_Simulation_On"),
}
"""GIZMO parameter tags and their alternate spellings (``begrun.c`` L1206-L1230, L1246-L1247, L1297-L1328)."""


def parameter(params: dict, tag: str):
    """(key, value) of a GIZMO parameter under either of its names, or (None, None)."""
    for key in PARAMETER_ALIASES.get(tag, (tag,)):
        if key in params:
            return key, params[key]
    return None, None


def kernel_of_id(filename, value) -> tuple[int, str | None, str]:
    """(ID, snapcheck kernel or None when snapcheck has not got it, source text) of ``Kernel_Function_ID``.

    Examples
    --------
    >>> kernel_of_id("snap.hdf5", 6)[:2], kernel_of_id("snap.hdf5", 4)[:2], kernel_of_id("snap.hdf5", 5)[:2]
    ((6, 'wendland_c2'), (4, 'quintic_spline'), (5, None))
    >>> round(0.056 / plummer_support_factor(3), 6), round(0.06 / plummer_support_factor(6), 6)  # eps = 0.02
    (0.02, 0.02)
    """
    kid = checks.number(filename, "/Header/Kernel_Function_ID", value, integer=True)
    if kid not in KERNELS:
        raise CorruptDataError(filename, f"/Header/Kernel_Function_ID = {kid}: GIZMO's kernel.h defines 1-9 only")
    name, what, _ = KERNELS[kid]
    if name is None:
        return kid, None, (f"Header Kernel_Function_ID = {kid} ({what}): not a kernel snapcheck implements; "
                           "pass --kernel to audit with another")
    return kid, name, f"Header Kernel_Function_ID = {kid} ({what}; GIZMO kernel.h)"


def plummer_support_factor(kernel_id: int) -> float | None:
    """Gravity-kernel support per Plummer-equivalent eps that GIZMO uses for ``kernel_id`` (None: unknown)."""
    return KERNELS.get(int(kernel_id), (None, "", None))[2]


def softening_from_header(filename, header: dict, kernel_id: int) -> tuple[float | None, float | None, str]:
    """(comoving Plummer eps, comoving gas kernel support ForceSoftening[0], source) in code length units."""
    extent = header.get("Fixed_ForceSoftening_Keplerian_Kernel_Extent")
    if extent is None:
        return None, None, "not in the file (no Header/Fixed_ForceSoftening_Keplerian_Kernel_Extent)"
    values = np.atleast_1d(np.asarray(extent))
    if values.dtype.kind not in "biuf" or values.size == 0:
        raise CorruptDataError(filename, f"/Header/Fixed_ForceSoftening_Keplerian_Kernel_Extent: {extent!r} is not numeric")
    support = checks.number(filename, "/Header/Fixed_ForceSoftening_Keplerian_Kernel_Extent[0]", float(values[0]))
    if not (math.isfinite(support) and support > 0):
        raise CorruptDataError(filename, f"/Header/Fixed_ForceSoftening_Keplerian_Kernel_Extent[0] = {support!r}: "
                               "a gravity kernel support must be positive")
    factor = plummer_support_factor(kernel_id)
    if factor is None:
        return None, support, (f"Header Fixed_ForceSoftening_Keplerian_Kernel_Extent[0] = {support:g} is a kernel "
                               f"support, but Kernel_Function_ID = {kernel_id} gives no Plummer factor; pass --softening")
    return support / factor, support, (f"Header Fixed_ForceSoftening_Keplerian_Kernel_Extent[0] = {support:g} "
                                       f"(gravity kernel support) / {factor:.6g} (GIZMO's KERNEL_FAC_FROM_FORCESOFT_TO_"
                                       f"PLUMMER for kernel {kernel_id}, kernel.h L709)")


def neighbours_from_header(filename, header: dict) -> tuple[float | None, str]:
    """GIZMO's ``DesNumNgb`` from ``Header/Effective_Kernel_NeighborNumber`` (io.c L4598), or (None, why)."""
    value = header.get("Effective_Kernel_NeighborNumber")
    if value is None:
        return None, "not in the file (no Header/Effective_Kernel_NeighborNumber)"
    n = checks.positive_number(filename, "/Header/Effective_Kernel_NeighborNumber", value)
    if not 1.0 < n <= 1e4:
        raise CorruptDataError(filename, f"/Header/Effective_Kernel_NeighborNumber = {n!r}: a neighbour number must lie "
                               "in (1, 1e4]")
    return n, f"Header Effective_Kernel_NeighborNumber = {n:g} (GIZMO's DesNumNgb)"


def min_hsml_from_parameters(filename, params: dict, where: str, support: float | None) -> tuple[float | None, str]:
    """(MinHsml in comoving code units, source) from ``MinGasHsmlFractional`` and the gas kernel support."""
    key, frac = parameter(params, "MinGasHsmlFractional")
    if key is None:
        return None, f"no MinGasHsmlFractional in {where}"
    frac = checks.number(filename, f"{where} {key}", frac)
    if frac < 0:
        raise CorruptDataError(filename, f"{where} {key} = {frac!r}: must be >= 0")
    if support is None:
        return None, f"{where} {key} = {frac:g}, but the gas kernel support ForceSoftening[0] is unknown"
    used = max(frac, MIN_HSML_FLOOR_FRACTION)
    floor = " (GIZMO's floor 5e-4, gravtree.c L777)" if used > frac else ""
    return used * support, (f"{where} {key} = {frac:g}{floor}: MinHsml = {used:g} x ForceSoftening[0] "
                            f"(gravtree.c L775), h_min = MinHsml / gamma_k")


def periodicity(config: dict, config_where: str | None, cosmological: bool) -> tuple[bool, str]:
    """Whether a GIZMO box is periodic, and why: the run's Config.sh if given, else the run type."""
    if config_where is not None:
        keys = [k for k in config if str(k).startswith(("BOX_PERIODIC", "BOX_SHEARING"))]
        if keys:
            return True, f"{config_where} {keys[0]}"
        return False, f"no BOX_PERIODIC in {config_where}"
    if cosmological:
        return True, ("GIZMO does not record BOX_PERIODIC (a compile option; io.c writes no Config): a comoving run is "
                      "taken as a periodic box; pass the run's Config.sh (--config) to be sure")
    return False, ("GIZMO does not record BOX_PERIODIC (a compile option; io.c writes no Config): a non-cosmological "
                   "run is taken as open (Header/BoxSize is written either way); pass the run's Config.sh (--config) "
                   "to be sure")


def adaptive_gravsoft(config: dict, config_where: str | None, gas_fields) -> tuple[str, str]:
    """("adaptive" or "constant", source) of GIZMO's gas softening."""
    if config_where is not None:
        keys = [k for k in config if str(k).startswith(("ADAPTIVE_GRAVSOFT_FORGAS", "ADAPTIVE_GRAVSOFT_FORALL"))]
        if keys:
            return "adaptive", f"{config_where} {keys[0]}: the gas softening is the kernel support (proto.h L142-L148)"
        return "constant", f"no ADAPTIVE_GRAVSOFT_* in {config_where}"
    for name in ("softening_kernel_radius", "ags_kernel_radius"):
        if name in gas_fields:
            return "adaptive", f"PartType0 holds {name} (written with adaptive gravitational softening, io.c L1552-L1571)"
    return "constant", ("GIZMO does not record ADAPTIVE_GRAVSOFT_* and the file has no Softening_KernelRadius: constant "
                        "softening assumed; pass the run's Config.sh (--config) to be sure")
