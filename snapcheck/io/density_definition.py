"""How the code that wrote a snapshot defines its density estimate: the one source for every solve.

A :class:`DensityDefinition` holds the SPH kernel, the neighbour number N_ngb, the equivalent
eta (SWIFT's eta_res, N_ngb = (4 pi / 3) (gamma_k eta)^3) and how neighbours are counted,
each with its source, after the user's overrides (``kernel``, ``eta``, ``neighbours``). The
snapshot's :class:`~snapcheck.criteria.Resolution` takes its kernel and eta from it, and
:func:`snapcheck.sph.recompute_density` (hence the audit's density stage) solves with it, so what
the report states is what was solved with.

Which of N_ngb and eta is the run's own parameter depends on the code: SWIFT sets eta
(``SPH:resolution_eta``), the Gadget family N_ngb (``DesNumNgb``; GIZMO's
``Effective_Kernel_NeighborNumber``). That one is kept when the kernel is overridden, and the
other follows. A moving mesh (AREPO) has neither: its cells are not recomputed
(``recompute`` is False), and eta is the value that makes the paper's l_smooth the cell radius.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Callable, Mapping

from ..errors import MissingResolutionError
from ..sph.definitions import definition_for_code
from ..sph.kernels import get_kernel
from ..units import DEFAULT_ETA
from .arepo import CELL_RADIUS_ETA_NOTE, eta_of_cell_radius

__all__ = ["DensityDefinition", "resolve_density_definition", "eta_of_neighbours", "neighbours_of_eta"]


def neighbours_of_eta(eta: float, gamma_k: float) -> float:
    """N_ngb = (4 pi / 3) (gamma_k eta)^3.

    Examples
    --------
    >>> round(neighbours_of_eta(1.2348, 1.936492), 2)     # SWIFT's default with Wendland C2
    57.27
    """
    return 4.0 * math.pi / 3.0 * (gamma_k * eta) ** 3


def eta_of_neighbours(n_ngb: float, gamma_k: float) -> float:
    """The eta of a neighbour number, (3 N_ngb / 4 pi)^(1/3) / gamma_k: the inverse of :func:`neighbours_of_eta`.

    Examples
    --------
    >>> round(eta_of_neighbours(32, 1.825742), 4)          # GIZMO's 32 with the cubic spline
    1.0787
    """
    return (3.0 * n_ngb / (4.0 * math.pi)) ** (1.0 / 3.0) / gamma_k


_WEIGHTING = {"swift": "counted unweighted, (4 pi/3) H^3 sum_j W(r_ij, H)",
              "gadget": "counted mass-weighted, (4 pi/3) H^3 rho_i / m_i"}


@dataclass(frozen=True)
class DensityDefinition:
    """Kernel, neighbour number, eta and neighbour counting of a snapshot's density estimate.

    Attributes
    ----------
    kernel : str
    n_ngb : float
        Target neighbour number of ``definition``.
    eta : float
        SWIFT's eta_res equivalent to ``n_ngb`` for this kernel (what the criteria use).
    definition : {"swift", "gadget"}
        Unweighted or mass-weighted neighbour count (:func:`snapcheck.sph.density`).
    recompute : bool
        False for a moving mesh: its cell densities are mass / volume, there is nothing to solve.
    sources : mapping
        ``kernel``, ``neighbours``, ``eta``, ``definition`` -> where each came from.
    """

    kernel: str
    n_ngb: float
    eta: float
    definition: str
    recompute: bool = True
    sources: Mapping[str, str] = field(default_factory=dict)

    def describe(self) -> str:
        """One line: what a density recomputation of this snapshot uses, with the sources."""
        if not self.recompute:
            return (f"no density recomputation: {self.sources.get('definition', 'moving mesh')}; "
                    f"l_smooth = the cell radius (eta = {self.eta:.4g} with {self.kernel}'s gamma_k)")
        return (f"kernel {self.kernel} ({self.sources.get('kernel', '')}); N_ngb = {self.n_ngb:.6g} "
                f"({self.sources.get('neighbours', '')}), {_WEIGHTING.get(self.definition, self.definition)}; "
                f"eta = {self.eta:.6g}")


def _estimated(estimate) -> bool:
    """Whether ``estimate`` gives a usable neighbour number (the data may lack the columns)."""
    if estimate is None:
        return False
    n_ngb, _ = estimate()
    return _number(n_ngb) and n_ngb > 1


def _number(value) -> bool:
    return isinstance(value, (int, float)) and not isinstance(value, bool) and math.isfinite(float(value))


def resolve_density_definition(parameters: Mapping[str, tuple], overridden: set, code: str,
                               derivations: Mapping, estimate: Callable[[], tuple] | None = None,
                               filename: str = "snapshot", definition_source: str = "") -> DensityDefinition:
    """The density definition of a snapshot from its resolution parameters (after overrides).

    Parameters
    ----------
    parameters : mapping
        :attr:`snapcheck.io.Snapshot.resolution_parameters`: ``kernel``, ``eta``, ``neighbours``
        -> ``(value, source)``; ``neighbours`` may be ``"estimate"`` (the code does not record it).
    overridden : set of str
        Which of them the user gave.
    code : str
    derivations : mapping
        The reader's ``neighbour_definition`` and ``hydro_method``.
    estimate : callable, optional
        Returns ``(N_ngb, source)`` from the data, for ``neighbours = "estimate"``.
    filename : str
    definition_source : str
        Where the neighbour counting comes from (the reader's source).

    Raises
    ------
    MissingResolutionError
        No kernel snapcheck implements (a GIZMO kernel it has not got).
    """
    kernel, k_src = parameters.get("kernel", (None, "not in the file"))
    if not kernel:
        raise MissingResolutionError("kernel", f"{filename}: {k_src}")
    gamma_k = get_kernel(kernel).gamma_k
    default_definition, default_ngb = definition_for_code(code)
    definition = derivations.get("neighbour_definition") or default_definition
    d_src = definition_source or f"{code}'s neighbour definition"
    moving = derivations.get("hydro_method") == "moving_mesh"
    n_val, n_src = parameters.get("neighbours", (None, ""))
    eta_val, eta_src = parameters.get("eta", (None, ""))
    sources = {"kernel": k_src, "definition": d_src}
    if "neighbours" in overridden:
        n_ngb, eta = float(n_val), eta_of_neighbours(float(n_val), gamma_k)
        sources["neighbours"], sources["eta"] = n_src, f"{n_src}: eta = (3 N / 4 pi)^(1/3) / gamma_k"
    elif "eta" in overridden or (eta_val is not None and not moving and not _number(n_val) and n_val != "estimate"):
        eta, n_ngb = float(eta_val), neighbours_of_eta(float(eta_val), gamma_k)
        sources["eta"], sources["neighbours"] = eta_src, f"(4 pi/3) (gamma_k eta)^3 from eta ({eta_src})"
    elif moving:  # the cell radius as l_smooth, whatever the kernel: eta follows gamma_k
        eta = eta_of_cell_radius(gamma_k)
        n_ngb = neighbours_of_eta(eta, gamma_k)
        sources["eta"], sources["neighbours"] = CELL_RADIUS_ETA_NOTE, n_src or "no neighbour number (moving mesh)"
    elif _number(n_val):
        n_ngb, eta = float(n_val), eta_of_neighbours(float(n_val), gamma_k)
        sources["neighbours"], sources["eta"] = n_src, f"{n_src}: eta = (3 N / 4 pi)^(1/3) / gamma_k"
    elif n_val == "estimate" and _estimated(estimate):
        n_ngb, e_src = estimate()
        eta = eta_of_neighbours(float(n_ngb), gamma_k)
        sources["neighbours"] = f"{e_src} ({n_src})"
        sources["eta"] = "from that N_ngb: eta = (3 N / 4 pi)^(1/3) / gamma_k"
    elif default_ngb is not None:
        n_ngb, eta = float(default_ngb), eta_of_neighbours(float(default_ngb), gamma_k)
        why = n_src or "not in the file"
        if n_val == "estimate":
            why += "; the file has no SmoothingLength and Density to estimate it from"
        sources["neighbours"] = f"default: snapcheck's usual DesNumNgb {default_ngb:g} for {code} ({why})"
        sources["eta"] = "default (from that N_ngb)"
    else:
        eta = DEFAULT_ETA
        n_ngb = neighbours_of_eta(eta, gamma_k)
        sources["eta"] = f"default: SWIFT's resolution_eta {DEFAULT_ETA} ({eta_src or 'not in the file'})"
        sources["neighbours"] = "(4 pi/3) (gamma_k eta)^3 from the default eta"
    return DensityDefinition(kernel=kernel, n_ngb=float(n_ngb), eta=float(eta), definition=definition,
                             recompute=not moving, sources=sources)
