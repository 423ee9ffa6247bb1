"""SPH density recomputation as each code defines it, with any minimum smoothing length.

:func:`density` works on arrays (unyt positions and masses); :func:`recompute_density` on a
snapshot, taking the kernel, the neighbour definition and the box from it. Both check their inputs,
convert them once to float64 pc and Msun, and hand them to a backend of :data:`BACKENDS`: the
numba kd-tree core (``"numba"``, :mod:`snapcheck.sph._solve`) or the brute-force ground truth
(``"reference"``, small N only).

Neighbour definitions (``definition=``), for particle i with kernel support H_i:

``"swift"``
    SWIFT's unweighted neighbour number: h_i^3 sum_j W(r_ij, h_i) = eta^3 with h = H / gamma_k,
    i.e. (4 pi / 3) H_i^3 sum_j W(r_ij, H_i) = N_ngb = (4 pi / 3) (gamma_k eta)^3
    (57.27 neighbours for Wendland C2 and eta = 1.2348). For equal masses this is
    h = eta (m / rho)^(1/3), eq. (7) of Ploeckinger et al. (2023).
``"gadget"``
    Gadget-2/3/4's mass-weighted number with the particle's own mass:
    (4 pi / 3) H_i^3 rho_i / m_i = N_ngb (``DesNumNgb``, 64 for Gadget-4's cubic spline).

In both, rho_i = sum_j m_j W(r_ij, H_i) over every particle within H_i, itself included, and
the solved support is clamped to [gamma_k h_min, gamma_k h_max].

Examples
--------
>>> import numpy as np, unyt
>>> g = (np.arange(12) + 0.5) * 10.0
>>> pos = np.stack(np.meshgrid(g, g, g, indexing="ij"), -1).reshape(-1, 3) * unyt.pc
>>> d = density(pos, np.full(len(pos), 1e4) * unyt.Msun, boxsize=120 * unyt.pc)
>>> rho = float(np.median(d.densities.to("Msun/pc**3")))
>>> print(f"{rho:.4f}")   # m / (10 pc)^3 = 10, +1.8 %: Wendland C2's bias at 57 neighbours
10.1839
>>> print(f"{float(np.median(d.smoothing_lengths)):.3f} pc = {1.2348 * (1e4 / rho) ** (1 / 3):.3f} pc")
12.273 pc = 12.273 pc

References
----------
Ploeckinger S., Nobels F. S. J., Schaller M., Schaye J., 2023, MNRAS, 528, 2930.
Springel V., 2005, MNRAS, 364, 1105 (Gadget-2's neighbour definition).
Schaller M. et al., 2024, MNRAS, 530, 2378 (SWIFT; Dehnen & Aly 2012 smoothing lengths).
"""

from __future__ import annotations

import math
import os
import sys
import warnings
from dataclasses import dataclass

import numpy as np
import unyt

from .. import units
from .._threads import parallel_ranges
from ..errors import (
    CorruptDataError,
    InvalidParameterError,
    MissingResolutionError,
    UnitError,
)
from ..geometry import wrap_into_box
from ..validation import box_sides, worker_count
from . import _solve
from ._kernel_sum import TARGET_CHUNK, kernel_sums
from ._reference import density_reference
from ._tree import build_tree_sorted, gather_in_order, group_nodes, node_of_slots, scatter_in_order
from .definitions import definition_for_code
from .kernels import Kernel, get_kernel

__all__ = ["DensityResult", "DensityConvergenceWarning", "density", "kernel_density", "recompute_density", "BACKENDS", "definition_for_code"]

_GROUP_CHUNK = 16  # groups per work item on the threads (clumps balance; a constant: same result for any thread count)
_LEAFSIZE = 16
_GROUP_MAX = 64  # particles per solve group (a tree node): one leaf walk serves them all (32: 2-4 % slower)


@dataclass(frozen=True)
class DensityResult:
    """Recomputed SPH densities and smoothing lengths, in the input (or ``snap.gas``) order.

    Attributes
    ----------
    densities : unyt_array, shape (N,), Msun/pc^3
    smoothing_lengths : unyt_array, shape (N,), pc
        SWIFT's h convention for every code: ``kernel_support / gamma_k``.
    kernel_support : unyt_array, shape (N,), pc
        H, the radius where the kernel falls to zero (what Gadget calls SmoothingLength).
    iterations : numpy.ndarray of int16, shape (N,)
        Newton/bisection steps of the h-rho solve (0 for clamped or not recomputed particles).
    neighbour_counts : numpy.ndarray of float, shape (N,)
        The weighted neighbour number of the definition used at the final H:
        (4 pi / 3) H^3 sum_j W_ij (``"swift"``) or (4 pi / 3) H^3 rho_i / m_i (``"gadget"``).
    converged : numpy.ndarray of bool, shape (N,)
        False where no H satisfies the definition (more exact duplicates than N_ngb, a box too
        small for N_ngb neighbours) or the iteration did not converge.
    at_h_min, at_h_max : numpy.ndarray of bool, shape (N,)
        The solved h fell below h_min (or rose above h_max) and was clamped there.
    recomputed : numpy.ndarray of bool, shape (N,)
        Which particles were solved; the others (``particles=`` subsets) carry the stored values
        (:func:`recompute_density`) or NaN (:func:`density`).
    h_min : unyt_quantity, pc
        The minimum smoothing length used (SWIFT convention; 0 = none).
    kernel : str
    definition : str
        ``"swift"`` or ``"gadget"``.
    n_ngb : float
        Target neighbour number N_ngb of the definition.
    hydrogen_mass_fraction : float
        X_H used by :attr:`nH`.
    """

    densities: unyt.unyt_array
    smoothing_lengths: unyt.unyt_array
    kernel_support: unyt.unyt_array
    iterations: np.ndarray
    neighbour_counts: np.ndarray
    converged: np.ndarray
    at_h_min: np.ndarray
    at_h_max: np.ndarray
    recomputed: np.ndarray
    h_min: unyt.unyt_quantity
    kernel: str
    definition: str
    n_ngb: float
    hydrogen_mass_fraction: float

    @property
    def nH(self) -> unyt.unyt_array:
        """Hydrogen number density X_H rho / m_H in cm^-3 (Ploeckinger et al. 2023, sec. 2.1)."""
        return units.density_to_nH(self.densities, X_H=self.hydrogen_mass_fraction)

    @property
    def n_not_converged(self) -> int:
        """Number of recomputed particles with ``converged = False`` (for the audit's summary)."""
        return int(np.count_nonzero(self.recomputed & ~self.converged))

    def __len__(self) -> int:
        return int(self.densities.shape[0])


# ----------------------------------------------------------------------------------------------
# backends: same signature, float64 pc / Msun in, dict of arrays for the targets out


def _solve_groups_of(tree_order, targets, n, start, end, left):
    """Targets in tree order and their groups (runs sharing a group node of :func:`group_nodes`).

    Returns ``order`` (targets[order] is in tree order), ``ttree`` (their tree slots; empty when
    every particle is a target: slot t is target t), ``group_start`` (group boundaries in the
    targets' tree order) and ``group_node`` (each group's node).
    """
    nodes = group_nodes(start, end, left, _GROUP_MAX)
    K = n if targets is None else targets.shape[0]
    if K == n:  # every particle (targets None or an arange): tree order is perm itself, groups are the nodes, and
        # the solver's targets are the slots themselves (an empty array says so: no arange of N held)
        return tree_order, np.empty(0, np.int64), np.concatenate((start[nodes], [n])).astype(np.int64), nodes
    rank = np.empty(n, np.int64)
    rank[tree_order] = np.arange(n)
    ttree = rank[targets]
    del rank
    order = np.argsort(ttree, kind="stable")
    ttree = np.ascontiguousarray(ttree[order])
    owner = node_of_slots(start, end, nodes, n)[ttree]
    cuts = np.flatnonzero(np.diff(owner)) + 1
    group_start = np.concatenate(([0], cuts, [K])).astype(np.int64)
    return order, ttree, group_start, owner[group_start[:-1]]


def _density_numba(inputs, kernel, n_ngb, mass_weighted, H_min, H_max, box, tol, workers, progress):
    """Kd-tree build, then :func:`snapcheck.sph._solve.solve_groups` over groups of targets, on ``workers`` threads.

    ``inputs`` (``"pos"`` pc, ``"mass"`` Msun, ``"guess"``: starting supports of the targets in pc
    or None, ``"targets"``: the indices to solve, None for every particle) is emptied as the arrays are used up: the build
    reorders the positions in place (they become the tree-order copy) and the solve keeps only
    tree-order copies of the rest.
    """
    inputs["tree"] = build_tree_sorted(inputs.pop("pos"), _LEAFSIZE, workers)
    return solve_on_tree(inputs, kernel, n_ngb, mass_weighted, H_min, H_max, box, tol, workers, progress)


def solve_on_tree(inputs, kernel, n_ngb, mass_weighted, H_min, H_max, box, tol, workers, progress=None):
    """The h-rho solve of :func:`_density_numba` on a built tree, ``inputs["tree"]``.

    ``inputs["tree"]`` is :func:`snapcheck.sph._tree.build_tree_sorted`'s tuple ``(perm, tpos,
    start, end, left, lo, hi)``; the other keys are those of :func:`_density_numba` but ``"pos"``.
    The dictionary is emptied as its arrays are used up (the tree's arrays are freed before the
    results are put back in the targets' order). A seam of its own so that the solve's kernels can
    be compiled on a one-leaf tree (:mod:`snapcheck.pipeline.precompile`) while another process
    compiles the tree build.
    """
    perm, tpos, start, end, left, lo, hi = inputs.pop("tree")
    targets = inputs.pop("targets")
    n = perm.shape[0]
    K = n if targets is None else targets.shape[0]
    tmass = gather_in_order(inputs.pop("mass"), perm, workers)
    order, ttree, group_start, group_node = _solve_groups_of(perm, targets, n, start, end, left)
    del targets
    H_guess = inputs.pop("guess")
    guess = np.empty(0) if H_guess is None else gather_in_order(np.asarray(H_guess, dtype=np.float64), order, workers)
    del H_guess
    group_guess = np.ascontiguousarray(_solve.group_guesses(start, end, left, lo, hi, float(n_ngb))[group_node])
    periodic = box is not None
    box_arr = np.ones(3) if box is None else np.ascontiguousarray(box, dtype=np.float64)
    # the guesses are the solved supports' array: the solver reads each target's guess before it
    # writes that target's H (:func:`_solve.solve_groups`), so one array of K floats serves both
    res = {"H": guess if guess.shape[0] else np.empty(K), "rho": np.empty(K), "ngb": np.empty(K),
           "iterations": np.zeros(K, np.uint8), "flags": np.zeros(K, np.uint8)}
    G = group_start.shape[0] - 1
    bar = None
    if progress:
        from tqdm.auto import tqdm

        bar = tqdm(total=K, unit="particle", desc="SPH density", file=sys.stderr)
    args = (ttree, group_start, group_guess, tpos, tmass, start, end, left, lo, hi, periodic, box_arr,
            kernel.kernel_id, kernel.norm, float(n_ngb), bool(mass_weighted), float(H_min), float(H_max), guess,
            float(tol), int(_solve.MAX_ITERATIONS), float(_solve.GUESS_TRUST), *res.values())

    def solve_and_count(ga, gb, *solve_args):
        _solve.solve_groups(ga, gb, *solve_args)
        bar.update(int(group_start[gb] - group_start[ga]))

    try:
        parallel_ranges(_solve.solve_groups if bar is None else solve_and_count, G, workers, _GROUP_CHUNK, *args)
    finally:
        if bar is not None:
            bar.close()
    del args, guess, tpos, tmass, start, end, left, lo, hi
    return _to_target_order(res, order, workers)


def _to_target_order(res, order, workers):
    """The solver's arrays (tree order) back in the targets' order, one array at a time (peak memory).

    The flag bits become the boolean arrays of the backend's result, the uint8 step counts int16.
    """
    out = {}
    for key in ("H", "rho", "ngb"):
        value = res.pop(key)
        out[key] = scatter_in_order(value, order, workers)
        del value
    it = res.pop("iterations")
    out["iterations"] = np.empty(it.shape[0], np.int16)
    out["iterations"][order] = it
    del it
    flags = scatter_in_order(res.pop("flags"), order, workers)
    for key, bit in (("converged", _solve.CONVERGED), ("at_h_min", _solve.AT_H_MIN), ("at_h_max", _solve.AT_H_MAX),
                     ("stalled", _solve.STALLED)):
        out[key] = (flags & bit) != 0
    return out



BACKENDS = {"numba": _density_numba, "reference": density_reference}
"""Density backends by name, all with the same signature (a dict of float64 pc and Msun arrays in)."""


# ----------------------------------------------------------------------------------------------
# input checks


def _short(value) -> str:
    if isinstance(value, np.ndarray) and value.size > 6:
        return f"<array of shape {value.shape}>"
    return repr(value)


def _positions(positions, box, name="positions"):
    """The positions as float64 pc, (N, 3), in an array of their own (the tree build reorders it)."""
    pos = units.internal_view(positions, "length", name) if isinstance(positions, unyt.unyt_array) \
        else None
    if pos is None:
        raise UnitError(name, _short(np.asarray(positions)), "needs a unit of length (for example pc)")
    if np.may_share_memory(pos, positions.d):  # the caller's array, in pc already: the one copy
        pos = np.array(pos, dtype=np.float64, ndmin=2)
    else:  # the conversion's own array
        pos = np.atleast_2d(np.asarray(pos, dtype=np.float64))
    if pos.ndim != 2 or pos.shape[1] != 3 or pos.shape[0] == 0:
        raise InvalidParameterError(name, f"<shape {np.shape(positions)}>", "must have shape (N, 3) with N >= 1")
    bad = ~np.isfinite(pos).all(axis=1)
    if bad.any():
        i = int(np.flatnonzero(bad)[0])
        raise InvalidParameterError(name, f"<shape {pos.shape}>",
                                    f"{int(bad.sum())} rows are NaN or infinite (first at index {i})")
    if box is not None:
        pos = wrap_into_box(pos, box)
    return np.ascontiguousarray(pos)


def _masses(masses, n):
    """The masses as float64 Msun, (N,); a view of ``masses`` (never written) when they are that already."""
    m = units.internal_view(masses, "mass", "masses") if isinstance(masses, unyt.unyt_array) else None
    if m is None:
        raise UnitError("masses", _short(np.asarray(masses)), "needs a unit of mass (for example Msun)")
    m = np.asarray(m, dtype=np.float64)
    if m.ndim == 0:
        m = np.full(n, float(m))
    if m.shape != (n,):
        raise InvalidParameterError("masses", f"<shape {m.shape}>", f"must be a scalar or have shape ({n},)")
    bad = ~(np.isfinite(m) & (m > 0.0))
    if bad.any():
        i = int(np.flatnonzero(bad)[0])
        raise InvalidParameterError("masses", f"<array of {n}>",
                                    f"must be positive and finite ({int(bad.sum())} are not, first at index {i})")
    return np.ascontiguousarray(m)


def _boxsize(boxsize):
    if boxsize is None:
        return None
    b = units.to_internal(boxsize, "length", "boxsize") if isinstance(boxsize, unyt.unyt_array) else None
    if b is None:
        raise UnitError("boxsize", boxsize, "needs a unit of length (for example pc), or None for open boundaries")
    if np.ndim(b) > 1 or np.size(b) not in (1, 3):
        raise InvalidParameterError("boxsize", boxsize, "must be one value or one per axis")
    return box_sides(b)


def _length_scalar(value, name, allow_none=False):
    if value is None:
        if allow_none:
            return None
        raise InvalidParameterError(name, value, "must be a length")
    v = units.to_internal(value, "length", name)
    v = float(np.asarray(v))
    if not (v >= 0.0) or math.isnan(v):
        raise InvalidParameterError(name, value, "must be a non-negative length")
    return v


def _targets(particles, n):
    if particles is None:
        return np.arange(n, dtype=np.int64)
    p = np.asarray(particles)
    if p.dtype == bool:
        if p.shape != (n,):
            raise InvalidParameterError("particles", f"<bool mask of shape {p.shape}>", f"a mask needs shape ({n},)")
        return np.flatnonzero(p).astype(np.int64)
    if not np.issubdtype(p.dtype, np.integer) or p.ndim != 1:
        raise InvalidParameterError("particles", _short(p), "must be a boolean mask or a 1D array of indices")
    if p.size and (p.min() < -n or p.max() >= n):
        raise InvalidParameterError("particles", _short(p), f"indices must lie in [0, {n})")
    p = np.where(p < 0, p + n, p).astype(np.int64)
    if p.size > 1 and np.all(p[1:] > p[:-1]):  # already sorted and unique (the usual case): no sort
        return p
    return np.unique(p)


# ----------------------------------------------------------------------------------------------
# public functions


def density(positions, masses, *, kernel="wendland_c2", eta=1.2348, h_min=0, h_max=None, boxsize=None,
            h_guess=None, tolerance=1e-4, workers=None, definition="swift", n_ngb=None, progress=False,
            backend="numba", particles=None, hydrogen_mass_fraction=None) -> DensityResult:
    """Solve each particle's smoothing length and SPH density from positions and masses.

    Parameters
    ----------
    positions : unyt_array, shape (N, 3), length
        Particle positions. In a periodic box they are wrapped into [0, L).
    masses : unyt_array, shape (N,) or scalar, mass
        Particle masses (unequal masses enter the sums mass-weighted).
    kernel : str or Kernel
        Kernel name (:data:`snapcheck.sph.KERNELS`), default Wendland C2.
    eta : float
        SWIFT's resolution eta; sets N_ngb = (4 pi / 3) (gamma_k eta)^3 unless ``n_ngb`` is given.
    h_min, h_max : unyt_quantity, length, optional
        Clamps on the smoothing length in SWIFT's h convention (support = gamma_k h); ``0`` and
        ``None`` mean none.
    boxsize : unyt_quantity or unyt_array of shape (3,), length, optional
        Periodic box side(s); None for open boundaries.
    h_guess : unyt_array, shape (N,), length, optional
        Starting smoothing lengths (SWIFT convention), e.g. the stored ones; only speed depends on it.
    tolerance : float
        Relative tolerance on h (SWIFT's default 1e-4).
    workers : int, optional
        Threads; None or -1 use all. Results are identical for every value.
    definition : {"swift", "gadget"}
        Neighbour-number definition, see the module notes.
    n_ngb : float, optional
        Target neighbour number N_ngb (Gadget's ``DesNumNgb``); overrides ``eta``.
    progress : bool
        Show a tqdm progress bar on stderr.
    backend : {"numba", "reference"}
        ``"reference"`` is the O(N^2) brute force for tests.
    particles : array of int or bool mask, optional
        Solve only these particles (every particle still enters their sums); the others get NaN
        and ``recomputed = False``.
    hydrogen_mass_fraction : float, optional
        X_H for :attr:`DensityResult.nH` (default :data:`snapcheck.units.X_H`).

    Returns
    -------
    DensityResult

    Raises
    ------
    InvalidParameterError, UnitError
        For arrays of the wrong shape, NaN or infinite coordinates, non-positive masses, missing
        units, or parameters out of range.

    Warns
    -----
    DensityConvergenceWarning
        When a particle that has a solution did not reach it within the iteration limit (it keeps
        ``converged = False``; :attr:`DensityResult.n_not_converged` counts all unconverged ones).
        The safeguarded iteration converges from any starting h, so this signals a bug.

    Notes
    -----
    With h_min = 0 and equal masses, h = eta (m / rho)^(1/3), eq. (7) of Ploeckinger et al.
    (2023); a positive h_min reproduces what the simulation computed with its minimum smoothing
    length (sec. 3.1), where dense gas clumped below h_min gets an underestimated density (Fig. 2).
    A particle whose kernel needs more than half a periodic box, or that shares its position with
    more than N_ngb others, has no solution: it gets ``converged = False`` (and the support is
    half the box, or the distance to its nearest distinct neighbour).
    """
    k = get_kernel(kernel)
    if definition not in ("swift", "gadget"):
        raise InvalidParameterError("definition", definition, 'must be "swift" or "gadget"')
    if backend not in BACKENDS:
        raise InvalidParameterError("backend", backend, f"unknown backend; known: {', '.join(BACKENDS)}")
    if n_ngb is None:
        if not (isinstance(eta, (int, float, np.floating)) and eta > 0 and math.isfinite(eta)):
            raise InvalidParameterError("eta", eta, "must be a positive number")
        n_ngb = 4.0 * math.pi / 3.0 * (k.gamma_k * float(eta)) ** 3
    else:
        if not (isinstance(n_ngb, (int, float, np.integer, np.floating)) and n_ngb > 1 and math.isfinite(n_ngb)):
            raise InvalidParameterError("n_ngb", n_ngb, "must be a number above 1")
        n_ngb = float(n_ngb)
    if not (isinstance(tolerance, (int, float, np.floating)) and 0 < tolerance <= 0.1):
        raise InvalidParameterError("tolerance", tolerance, "must lie in (0, 0.1]")
    x_h = units.X_H if hydrogen_mass_fraction is None else float(hydrogen_mass_fraction)
    if not 0.0 < x_h <= 1.0:
        raise InvalidParameterError("hydrogen_mass_fraction", hydrogen_mass_fraction, "must lie in (0, 1]")
    box = _boxsize(boxsize)
    pos = _positions(positions, box)
    n = pos.shape[0]
    mass = _masses(masses, n)
    hmin = _length_scalar(h_min, "h_min")
    hmax = _length_scalar(h_max, "h_max", allow_none=True)
    if hmax is not None and hmax <= hmin:
        raise InvalidParameterError("h_max", h_max, f"must be larger than h_min = {hmin} pc")
    H_min = k.gamma_k * hmin
    H_max = math.inf if hmax is None else k.gamma_k * hmax
    targets = None if particles is None else _targets(particles, n)
    full = targets is None or targets.shape[0] == n
    if full:
        targets = None  # every particle (sorted unique indices of all n are an arange): none held
    guess = None
    if h_guess is not None:
        g = units.internal_view(h_guess, "length", "h_guess") if isinstance(h_guess, unyt.unyt_array) else None
        if g is None:
            raise UnitError("h_guess", _short(np.asarray(h_guess)), "needs a unit of length")
        g = np.broadcast_to(np.asarray(g, dtype=np.float64), (n,))
        guess = np.where(np.isfinite(g) & (g > 0), g, 0.0)
        del g
        if full:
            guess *= k.gamma_k
        else:
            guess = guess[targets] * k.gamma_k
    threads = worker_count(workers)
    if targets is not None and targets.size == 0:  # nothing to solve (e.g. no particle at h_min)
        raw = {key: np.empty(0, dtype) for key, dtype in (
            ("H", float), ("rho", float), ("ngb", float), ("iterations", np.int16), ("converged", bool),
            ("at_h_min", bool), ("at_h_max", bool))}
    else:
        inputs = {"pos": pos, "mass": mass, "guess": guess, "targets": targets}
        del pos, mass, guess  # the backend drops each once it has its own copy (peak memory)
        raw = BACKENDS[backend](inputs, k, n_ngb, definition == "gadget", H_min, H_max, box, float(tolerance),
                                threads, bool(progress))
    _warn_stalled(raw, targets)
    return _assemble(raw, targets, n, k, definition, n_ngb, hmin, x_h)


class DensityConvergenceWarning(RuntimeWarning):
    """Some particles' h-rho solve hit the iteration (or gather) limit although a root exists."""


def _warn_stalled(raw, targets):
    stalled = raw.get("stalled")
    if stalled is None or not stalled.any():
        return
    rows = np.flatnonzero(stalled) if targets is None else targets[np.flatnonzero(stalled)]
    shown = ", ".join(str(int(r)) for r in rows[:6]) + (", ..." if rows.size > 6 else "")
    warnings.warn(f"{rows.size} particle(s) did not converge in the h-rho solve (rows {shown}); they have "
                  f"converged=False and their density is unreliable (DensityResult.n_not_converged)",
                  DensityConvergenceWarning, stacklevel=3)


def kernel_density(positions, masses, smoothing_lengths, *, kernel="wendland_c2", boxsize=None, workers=None,
                   particles=None) -> unyt.unyt_array:
    """SPH density at given smoothing lengths: rho_i = sum_j m_j W(r_ij, H_i), no h-rho solve.

    This is what a code stores as Density when its h is fresh, so it checks a snapshot's stored
    densities (SWIFT's mid-run snapshots hold drifted predictions instead; see the fixture notes).

    Parameters
    ----------
    positions : unyt_array, shape (N, 3), length
    masses : unyt_array, shape (N,) or scalar, mass
    smoothing_lengths : unyt_array, shape (N,), length
        SWIFT's h convention (support H = gamma_k h); for Gadget-style supports pass
        ``H / kernel.gamma_k``.
    kernel : str or Kernel
    boxsize : unyt_quantity or unyt_array of shape (3,), length, optional
        Periodic box; None for open boundaries.
    workers : int, optional
        Threads (None: all).
    particles : array of int or bool mask, optional
        Only these particles (the others get NaN).

    Returns
    -------
    unyt_array, shape (N,), Msun/pc^3

    Examples
    --------
    >>> import numpy as np, unyt
    >>> g = (np.arange(10) + 0.5) * 10.0
    >>> pos = np.stack(np.meshgrid(g, g, g, indexing="ij"), -1).reshape(-1, 3) * unyt.pc
    >>> rho = kernel_density(pos, 1e3 * unyt.Msun, np.full(1000, 20.0) * unyt.pc, boxsize=100 * unyt.pc)
    >>> print(f"{float(rho[0].to('Msun/pc**3')):.2f}")   # m / (10 pc)^3 = 1
    1.00
    """
    k = get_kernel(kernel)
    box = _boxsize(boxsize)
    pos = _positions(positions, box)
    n = pos.shape[0]
    mass = _masses(masses, n)
    h = units.to_internal(smoothing_lengths, "length", "smoothing_lengths") \
        if isinstance(smoothing_lengths, unyt.unyt_array) else None
    if h is None:
        raise UnitError("smoothing_lengths", _short(np.asarray(smoothing_lengths)), "needs a unit of length")
    h = np.broadcast_to(np.asarray(h, dtype=np.float64), (n,))
    if not (np.isfinite(h).all() and (h > 0).all()):
        raise InvalidParameterError("smoothing_lengths", _short(h), "must be positive and finite")
    H = h * k.gamma_k
    if box is not None and H.max() >= 0.5 * box.min():
        raise InvalidParameterError("smoothing_lengths", _short(h), "kernel supports must stay below half the box")
    targets = _targets(particles, n)
    threads = worker_count(workers)
    tree = build_tree_sorted(pos, _LEAFSIZE, threads)
    del pos
    rho = np.full(n, np.nan)
    rho[targets] = sums_on_tree(tree, mass, H, targets, k, box, threads)
    return unyt.unyt_array(rho, "Msun/pc**3")


def sums_on_tree(tree, mass, H, targets, kernel: Kernel, box, workers) -> np.ndarray:
    """Kernel sums of :func:`kernel_density` on a built tree: the densities [Msun/pc^3] of ``targets``.

    ``tree`` is :func:`snapcheck.sph._tree.build_tree_sorted`'s tuple; ``mass`` [Msun] and ``H``
    (kernel supports [pc]) are per particle in the input order, ``targets`` int64 indices; ``box``
    the box sides [pc] or None. A seam of its own for :mod:`snapcheck.pipeline.precompile`.
    """
    perm, tpos, start, end, left, lo, hi = tree
    del tree
    n = perm.shape[0]
    threads = workers
    k = kernel
    rank = np.empty(n, np.int64)
    rank[perm] = np.arange(n)
    ttree = rank[targets]
    order = np.argsort(ttree, kind="stable")
    ttree = np.ascontiguousarray(ttree[order])
    Ht = np.ascontiguousarray(H[targets][order])
    tmass = gather_in_order(mass, perm, threads)
    box_arr = np.ones(3) if box is None else box
    out = np.empty(targets.shape[0])
    parallel_ranges(kernel_sums, targets.shape[0], threads, TARGET_CHUNK, ttree, Ht, tpos, tmass, start, end, left, lo,
                    hi, box is not None, box_arr, k.kernel_id, k.norm, out)
    rho = np.empty(targets.shape[0])
    rho[order] = out
    return rho


def _assemble(raw, targets, n, k: Kernel, definition, n_ngb, hmin, x_h) -> DensityResult:
    full = targets is None or targets.shape[0] == n
    if full:
        H, rho = raw["H"], raw["rho"]
        ngb, it = raw["ngb"], raw["iterations"]
        conv, amin, amax = raw["converged"], raw["at_h_min"], raw["at_h_max"]
        recomputed = np.ones(n, bool)
    else:
        H = np.full(n, np.nan)
        rho = np.full(n, np.nan)
        ngb = np.full(n, np.nan)
        it = np.zeros(n, np.int16)
        conv = np.ones(n, bool)
        amin = np.zeros(n, bool)
        amax = np.zeros(n, bool)
        recomputed = np.zeros(n, bool)
        H[targets], rho[targets], ngb[targets] = raw["H"], raw["rho"], raw["ngb"]
        it[targets], conv[targets] = raw["iterations"], raw["converged"]
        amin[targets], amax[targets] = raw["at_h_min"], raw["at_h_max"]
        recomputed[targets] = True
    return DensityResult(
        densities=unyt.unyt_array(rho, "Msun/pc**3"),
        smoothing_lengths=unyt.unyt_array(H / k.gamma_k, "pc"),
        kernel_support=unyt.unyt_array(H, "pc"),
        iterations=it, neighbour_counts=ngb, converged=conv, at_h_min=amin, at_h_max=amax,
        recomputed=recomputed, h_min=unyt.unyt_quantity(hmin, "pc"), kernel=k.name,
        definition=definition, n_ngb=float(n_ngb), hydrogen_mass_fraction=x_h,
    )


def _check_snapshot_argument(snap) -> None:
    """``snap`` must be an opened snapshot (or an object with ``gas`` and ``code`` like one)."""
    if isinstance(snap, (str, bytes, os.PathLike)):
        raise InvalidParameterError("snap", snap, "must be a Snapshot: open the file first, "
                                    "recompute_density(snapcheck.open(path))")
    has_gas = hasattr(type(snap), "gas") or "gas" in getattr(snap, "__dict__", {})
    if not has_gas or not hasattr(snap, "code"):
        text = " ".join(repr(snap).split())
        raise InvalidParameterError("snap", snap if len(text) <= 60 else text[:57] + "...",
                                    "must be a Snapshot from snapcheck.open(path)")


def density_settings(snap) -> dict:
    """How a snapshot's own code computes its densities: the keywords of :func:`density` for its gas.

    The one place the solve's configuration comes from a snapshot, for the in-memory audit
    (:func:`recompute_density`) and every chunk of a chunked one: ``kernel`` (a :class:`Kernel`),
    ``definition`` and ``n_ngb``, from the snapshot's ``density_definition``
    (:mod:`snapcheck.io.density_definition`: the file's kernel and neighbour number as its code
    defines them, after ``kernel``/``eta``/``neighbours`` overrides); ``boxsize`` (periodic boxes
    only) and ``hydrogen_mass_fraction`` (the snapshot's one X_H, as its reader decided it). A
    snapshot-like object without ``density_definition``, and a moving mesh (whose cells the
    in-memory audit does not recompute), get the code's conventions
    (:func:`definition_for_code`; ``Parameters/DesNumNgb``).
    """
    out = {"boxsize": snap.boxsize if getattr(snap, "periodic", False) else None,
           "hydrogen_mass_fraction": getattr(snap, "hydrogen_mass_fraction", None)}  # None: density()'s default
    spec = getattr(snap, "density_definition", None)  # snapcheck.io: kernel, N_ngb, eta after the overrides
    if spec is not None and spec.recompute:
        out["kernel"], out["definition"], out["n_ngb"] = get_kernel(spec.kernel), spec.definition, spec.n_ngb
        return out
    # a snapshot-like object built by hand, or a moving mesh (an SPH estimate over its cells): the code's conventions
    definition, default_ngb = definition_for_code(str(snap.code))
    params = getattr(snap, "parameters", None) or {}
    out["kernel"] = get_kernel(getattr(snap, "kernel", None) or ("wendland_c2" if definition == "swift" else "cubic_spline"))
    out["definition"] = definition
    if definition == "gadget":
        out["n_ngb"] = float(params.get("DesNumNgb", default_ngb))
    else:
        out["eta"] = getattr(snap, "eta", None) or units.DEFAULT_ETA
    return out


def recompute_density(snap, h_min=0, *, workers=None, particles="all", progress=None,
                      tolerance=1e-4) -> DensityResult:
    """Recompute a snapshot's gas densities as its own code would, with any minimum smoothing length.

    Parameters
    ----------
    snap : snapcheck.io Snapshot
        From :func:`snapcheck.open`: its ``density_definition`` (kernel, N_ngb, eta and how
        neighbours are counted, after the user's ``kernel``/``eta``/``neighbours`` overrides),
        box and hydrogen mass fraction are used. For a snapshot-like object without
        ``density_definition``, its code's conventions (:func:`definition_for_code`).
    h_min : 0, "snapshot" or unyt_quantity (length)
        0 removes the clamp (the audit's "h_min -> 0"); ``"snapshot"`` uses the run's own
        ``snap.resolution.h_min``, which reproduces the stored densities; a length sets any value
        (SWIFT's h convention, support = gamma_k h).
    workers : int, optional
        Threads (None: all).
    particles : {"all", "at_h_min"}
        ``"at_h_min"`` solves only the particles whose stored h is at the snapshot's h_min, within
        1e-4 (SWIFT's default h tolerance): a quick audit, since the others' densities do not change
        when h_min is lowered. Every particle still enters their sums. The others keep their stored
        density and h, with ``recomputed = False``.
    progress : bool, optional
        Progress bar; None shows it when stderr is a terminal.
    tolerance : float
        Relative tolerance on h (SWIFT's default 1e-4), passed to :func:`density`.

    Returns
    -------
    DensityResult
        Arrays in ``snap.gas`` order.

    Raises
    ------
    MissingResolutionError
        ``h_min="snapshot"`` or ``particles="at_h_min"`` on a snapshot whose h_min is unknown.
    InvalidParameterError
        A moving-mesh snapshot (AREPO): its densities are cell mass over volume.
    CorruptDataError
        NaN or infinite gas coordinates, or non-positive masses, in the file.
    InvalidParameterError
        ``snap`` is not a snapshot (a path, a number...).
    """
    _check_snapshot_argument(snap)
    gas = snap.gas
    code = str(snap.code)
    spec = getattr(snap, "density_definition", None)  # snapcheck.io's, with the user's overrides
    if spec is not None and not spec.recompute:
        raise InvalidParameterError("snap", code, f"{spec.describe()}: there is no SPH density to recompute")
    settings = density_settings(snap)
    kernel = settings["kernel"]
    needs_h_min = (isinstance(h_min, str) and h_min == "snapshot") or particles == "at_h_min"
    resolution = getattr(snap, "resolution", None) if needs_h_min else None  # a complete Resolution only then
    snap_hmin = getattr(resolution, "h_min", None) if resolution is not None else None
    filename = str(getattr(snap, "filename", None) or getattr(snap, "path", None) or "snapshot")

    if isinstance(h_min, str):
        if h_min != "snapshot":
            raise InvalidParameterError("h_min", h_min, 'must be 0, "snapshot" or a length')
        if snap_hmin is None:
            raise MissingResolutionError("h_min", "the snapshot does not record it; pass h_min as a length, "
                                         "e.g. h_min=77.5*unyt.pc")
        h_min_value = snap_hmin
    else:
        h_min_value = h_min
    if particles not in ("all", "at_h_min"):
        raise InvalidParameterError("particles", particles, 'must be "all" or "at_h_min"')

    coordinates = gas.coordinates
    masses = gas.masses
    stored_h = gas.smoothing_lengths
    c = np.asarray(coordinates.d if hasattr(coordinates, "d") else coordinates)
    if c.ndim != 2 or not np.isfinite(c).all():
        raise CorruptDataError(filename, "gas Coordinates hold NaN or infinite values (or have the wrong shape)")
    mvals = np.asarray(masses.d if hasattr(masses, "d") else masses)
    if not (np.isfinite(mvals).all() and (mvals > 0).all()):
        raise CorruptDataError(filename, "gas Masses hold non-positive, NaN or infinite values")
    n = c.shape[0]
    subset = None
    fill = None
    if particles == "at_h_min":
        if snap_hmin is None:
            raise MissingResolutionError("h_min", 'particles="at_h_min" needs the snapshot\'s h_min; '
                                         'use particles="all"')
        h_snap = float(units.to_internal(snap_hmin, "length", "snap.resolution.h_min"))
        h_stored = np.asarray(units.to_internal(stored_h, "length", "smoothing_lengths"))
        subset = np.flatnonzero(units.at_h_min_mask(h_stored, h_snap))
        fill = {"H": h_stored * kernel.gamma_k,
                "rho": np.asarray(units.to_internal(gas.densities, "density", "densities")),
                "at_h_min": np.zeros(n, bool)}
    if progress is None:
        progress = bool(getattr(sys.stderr, "isatty", lambda: False)())
    result = density(coordinates, masses, h_min=h_min_value, h_guess=stored_h, workers=workers, progress=progress,
                     particles=subset, tolerance=tolerance, **settings)
    if fill is None:
        return result
    sel = ~result.recomputed
    rho = result.densities.d.copy()
    H = result.kernel_support.d.copy()
    rho[sel] = fill["rho"][sel]
    H[sel] = fill["H"][sel]
    return DensityResult(
        densities=unyt.unyt_array(rho, "Msun/pc**3"), smoothing_lengths=unyt.unyt_array(H / kernel.gamma_k, "pc"),
        kernel_support=unyt.unyt_array(H, "pc"), iterations=result.iterations,
        neighbour_counts=result.neighbour_counts, converged=result.converged, at_h_min=result.at_h_min,
        at_h_max=result.at_h_max, recomputed=result.recomputed, h_min=result.h_min, kernel=result.kernel,
        definition=result.definition, n_ngb=result.n_ngb, hydrogen_mass_fraction=result.hydrogen_mass_fraction,
    )
