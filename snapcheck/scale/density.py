"""Chunked SPH density: each chunk solves its own gas particles over its own + ghost particles.

The solve is :func:`snapcheck.sph.density` with ``particles=`` the owned rows, the snapshot's
own configuration (:func:`snapcheck.sph.density_settings`: kernel, neighbour definition, box) and
the stored h as the starting guess, exactly as :func:`snapcheck.sph.recompute_density` does for the
whole snapshot.
An owned particle's sums need every particle within its support H; the ghost layer holds every
particle within w_i of an owned particle i (:mod:`snapcheck.scale.ghosts`), with w_i =
``ghost_margin`` x its own stored support (:data:`PARTICLE_GHOSTS`; at most its cell's layer, the
margin x the cell's largest stored support, the layer the cells' boxes select candidates by).
After the solve, owned particles with H >= w_i are solved again, over the owned particles and a
layer 1.25 x their largest H wide around their own cells only (the chunk's other particles are
solved already), until none is left (or the layer covers half the box).

Density in Msun/pc^3, supports, h (SWIFT convention, H = gamma_k h) and widths in pc.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import partial

import numpy as np
import unyt

from ..errors import FieldNotFoundError
from ..sph import density, density_settings
from .ghosts import read_chunk
from .plan import Chunk, ChunkPlan

__all__ = ["KEYS", "OWNED_KEYS", "ChunkDensity", "solve_chunk"]

PARTICLE_GHOSTS = True
"""Keep a ghost only within an owned particle's own stored support x the ghost margin (:func:`_particle_widths`),
not within its cell's widest: the solve then checks each particle against its own width."""

KEYS = ("coordinates", "masses", "smoothing_lengths", "particle_ids")
OWNED_KEYS = ("smoothing_lengths", "particle_ids")
"""What only the owned rows need: the IDs and the stored h, the solve's starting guess of its targets
(:func:`snapcheck.sph.density` reads no other particle's guess); ghosts are positions and masses."""


@dataclass
class ChunkDensity:
    """The recomputed density of one chunk's owned gas particles (in the order they were read).

    Attributes
    ----------
    particle_ids : numpy.ndarray
    densities : numpy.ndarray, Msun/pc^3
    kernel_support : numpy.ndarray, pc
    smoothing_lengths : numpy.ndarray, pc (SWIFT's h)
    converged, at_h_min : numpy.ndarray of bool
    stored_h : numpy.ndarray, pc
    masses : numpy.ndarray, Msun
    n_read : int
        Owned + ghost particles of the largest layer read.
    redone : int
        Owned particles solved again with a wider layer.
    width_pc : float
        Final ghost width.
    """

    particle_ids: np.ndarray
    densities: np.ndarray
    kernel_support: np.ndarray
    smoothing_lengths: np.ndarray
    converged: np.ndarray
    at_h_min: np.ndarray
    stored_h: np.ndarray
    masses: np.ndarray
    n_read: int
    redone: int
    width_pc: float


def _particle_widths(factor: float, cells, cell_widths, h, of) -> np.ndarray:
    """The ghost width [pc] of owned rows of stored h ``h`` [pc] in cells ``of``: ``factor`` (gamma_k x the ghost margin) x h.

    At most the width of its cell (``cell_widths`` of the chunk's sorted ``cells``).
    """
    return np.minimum(np.maximum(factor * np.asarray(h, np.float64), 1e-9), cell_widths[np.searchsorted(cells, of)])


def _solve(plan, data, targets, h_min_pc, workers, tolerance):
    c = data.columns
    # the targets as a mask: the same sorted indices, without density()'s np.unique of an index
    # array (numpy's hash-based unique: 1.35 s per 1e6 indices, a quarter of the solve)
    n = c["masses"].shape[0]
    mask = np.zeros(n, bool)
    mask[targets] = True
    guess = c["smoothing_lengths"]  # the owned rows' (OWNED_KEYS): a ghost's guess is never read, NaN here
    if guess.shape[0] < n:
        guess = np.concatenate([guess, np.full(n - guess.shape[0], np.nan)])
    return density(unyt.unyt_array(c["coordinates"], "pc"), unyt.unyt_array(c["masses"], "Msun"),
                   h_min=unyt.unyt_quantity(h_min_pc, "pc"), h_guess=unyt.unyt_array(guess, "pc"),
                   workers=workers, particles=None if mask.all() else mask, progress=False, tolerance=tolerance,
                   **density_settings(plan.snapshot))


def solve_chunk(plan: ChunkPlan, chunk: Chunk, *, h_min=0.0, workers: int | None = None, tolerance: float = 1e-4,
                max_rounds: int = 8, select=None) -> ChunkDensity:
    """Solve the density of the chunk's own gas particles.

    Parameters
    ----------
    plan, chunk
        From :func:`snapcheck.scale.plan_chunks`.
    h_min : float (pc) or unyt_quantity
        Minimum smoothing length of the recomputation (0: none, the audit's h_min -> 0).
    workers : int, optional
        Numba threads (None: all; 1 inside a Dask worker with one thread).
    tolerance : float
        Relative tolerance of the h solve (:func:`snapcheck.sph.density`; SWIFT's default 1e-4).
        The solver's path (not its root) depends on which particles share a tree leaf, so at 1e-4
        a few particles in a thousand differ from the in-memory solve by up to the tolerance; at
        the audit's 1e-10 both end at the float64 root and agree to ~1e-14 (docs/scale.md).
    select : callable, optional
        ``select(stored h [pc] of the owned rows) -> bool mask``: solve only those (the audit's
        ``quick=True``: the particles at h_min); the others get density NaN, ``converged`` True
        and their stored support.

    Returns
    -------
    ChunkDensity
        Equal to the in-memory solve of the whole snapshot for these particles (same neighbours,
        same starting guess; only the solver's path and the order of the floating-point sums can
        differ).
    """
    ptype = plan.density_type
    h_min_pc = float(h_min.to_value("pc")) if hasattr(h_min, "to_value") else float(h_min)
    hmax = plan.table.types[ptype].hmax
    if hmax is None:
        raise FieldNotFoundError(plan.snapshot.filename, f"/{plan.table.types[ptype].group}", "SmoothingLengths",
                                 hint="the chunked density takes its ghost width from the stored smoothing lengths")
    cells = np.asarray(chunk.cells, dtype=np.int64)
    widths = np.maximum(hmax[cells] * plan.ghost_margin, 1e-9)  # each owned cell's own layer
    gamma = density_settings(plan.snapshot)["kernel"].gamma_k
    support = partial(_particle_widths, gamma * plan.ghost_margin, cells, widths)
    data = read_chunk(plan, chunk, ptype, list(KEYS), widths, owned_only=OWNED_KEYS,
                      particle_widths=support if PARTICLE_GHOSTS else None, workers=workers)
    n_own = data.n_owned
    empty = np.zeros(0)
    if n_own == 0:
        return ChunkDensity(np.zeros(0, np.int64), empty, empty, empty, np.zeros(0, bool), np.zeros(0, bool), empty,
                            empty, data.n_read, 0, float(widths.max(initial=0.0)))
    row_cell = np.searchsorted(cells, data.owned_cells)  # each owned row's entry of ``cells``
    layer = widths.copy()  # the width read so far around each owned cell
    stored_h = data.columns["smoothing_lengths"][:n_own]
    # the width each owned particle's ghosts were read for: its own (PARTICLE_GHOSTS), else its cell's
    reach = support(stored_h, data.owned_cells) if PARTICLE_GHOSTS else layer[row_cell]
    targets = np.arange(n_own) if select is None else np.flatnonzero(np.asarray(select(stored_h), bool))
    H, rho = gamma * stored_h, np.full(n_own, np.nan)
    conv, at_min = np.ones(n_own, bool), np.zeros(n_own, bool)
    if targets.size:
        res = _solve(plan, data, targets, h_min_pc, workers, tolerance)
        H[targets] = res.kernel_support.to_value("pc")[targets]
        rho[targets] = res.densities.to_value("Msun/pc**3")[targets]
        conv[targets] = res.converged[targets]
        at_min[targets] = res.at_h_min[targets]
    redone = 0
    box = plan.box
    full = np.inf if box is None else 0.5 * float(np.min(box))
    own = {k: v[:n_own] for k, v in data.columns.items()}
    n_read = data.n_read
    for _ in range(max_rounds):
        bad = targets[H[targets] >= reach[targets]]  # the rows solved (quick mode: those at h_min)
        bad = bad[reach[bad] < full]  # a layer of half the box holds every neighbour already
        if bad.size == 0:
            break
        # a wider layer around the cells of the particles to solve again only: the others are done
        need = np.zeros(cells.size)
        np.maximum.at(need, row_cell[bad], np.minimum(1.25 * H[bad], full))
        wider = need > 0
        layer[wider] = np.maximum(layer[wider], need[wider])
        data = read_chunk(plan, chunk, ptype, list(KEYS), np.where(wider, layer, 1e-9), owned=own,
                          owned_only=OWNED_KEYS)
        n_read = max(n_read, data.n_read)
        reach[bad] = layer[row_cell[bad]]  # read for their cells' whole layers now
        res = _solve(plan, data, bad, h_min_pc, workers, tolerance)
        H[bad] = res.kernel_support.to_value("pc")[bad]
        rho[bad] = res.densities.to_value("Msun/pc**3")[bad]
        conv[bad] = res.converged[bad]
        at_min[bad] = res.at_h_min[bad]
        redone += int(bad.size)
    width = float(layer.max(initial=0.0))
    c = data.columns
    return ChunkDensity(particle_ids=c["particle_ids"][:n_own].copy(), densities=rho, kernel_support=H,
                        smoothing_lengths=H / gamma, converged=conv, at_h_min=at_min,
                        stored_h=stored_h, masses=c["masses"][:n_own].copy(),
                        n_read=n_read, redone=redone, width_pc=width)
