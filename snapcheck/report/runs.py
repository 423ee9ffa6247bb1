"""Which audited snapshots are outputs of one run: the report's time series and the comparison.

A run's outputs share the code and the resolution parameters the run was started with; their
times differ. A cosmological run with comoving softening has a physical softening (and so h_min)
that changes from output to output, so it is recognised by its particle mass and h_min_ratio.
The functions take :class:`~snapcheck.pipeline.SnapshotAudit` objects (anything with ``.info``, a
:class:`~snapcheck.stages.SnapshotInfo`).

Examples
--------
>>> import unyt
>>> from types import SimpleNamespace as NS
>>> from snapcheck.criteria import Resolution
>>> res = Resolution(1e5 * unyt.Msun, 200 * unyt.pc, h_min=77.5 * unyt.pc)
>>> first = NS(info=NS(code="SWIFT", time_Myr=10.0, redshift=None, resolution=res))
>>> later = NS(info=NS(code="SWIFT", time_Myr=20.0, redshift=None, resolution=res))
>>> one_run(first, later), one_run(first, first)
(True, False)
"""

from __future__ import annotations

import math

__all__ = ["same_resolution", "same_comoving_resolution", "one_run"]


def same_resolution(a, b) -> bool:
    """Same particle mass, softening and h_min (to 1e-6 relative)."""
    ra, rb = a.info.resolution, b.info.resolution
    for x, y in ((ra.particle_mass, rb.particle_mass), (ra.softening, rb.softening), (ra.h_min, rb.h_min)):
        if x is None or y is None or not math.isclose(float(x.v), float(y.to_value(x.units)), rel_tol=1e-6,
                                                      abs_tol=1e-12):
            return False
    return True


def same_comoving_resolution(a, b) -> bool:
    """Two outputs of one cosmological run: the same particle mass, h_min_ratio, eta and kernel.

    Their physical softening and h_min differ when the softening is comoving (SWIFT's comoving
    softening up to its physical maximum, h_min = h_min_ratio x 3 epsilon / gamma_k), so they are
    compared through the parameters the run was started with.
    """
    ra, rb = a.info.resolution, b.info.resolution
    if a.info.redshift is None or b.info.redshift is None or ra.h_min_ratio is None or rb.h_min_ratio is None:
        return False
    return (math.isclose(float(ra.particle_mass.v), float(rb.particle_mass.to_value(ra.particle_mass.units)),
                         rel_tol=1e-6)
            and math.isclose(float(ra.h_min_ratio), float(rb.h_min_ratio), rel_tol=1e-6)
            and math.isclose(float(ra.eta), float(rb.eta), rel_tol=1e-6) and ra.kernel == rb.kernel)


def one_run(a, b) -> bool:
    """Whether ``a`` and ``b`` can be outputs of one run: same code, same resolution, distinct times."""
    if a.info.code != b.info.code or a.info.time_Myr is None or b.info.time_Myr is None:
        return False
    if a.info.time_Myr == b.info.time_Myr:
        return False
    return same_resolution(a, b) or same_comoving_resolution(a, b)
