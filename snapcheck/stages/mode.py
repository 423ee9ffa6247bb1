"""Box mode or galaxy mode: whether there is one galaxy to centre on, or a volume of many systems.

The paper's audit (Ploeckinger et al. 2023, sec. 4) is of one isolated galaxy: a galaxy centre,
clumps inside and outside its inner 3 kpc, a face-on stellar map. A cosmological volume (or any
periodic box that the gas fills) has no such centre: in **box mode** the audit finds no galaxy
centre, counts no clump as "outside the centre", and locates the clumps and the runaway-zone gas
in the haloes of a catalogue instead (:mod:`snapcheck.stages.haloes`).

:func:`decide_mode` decides from the snapshot: box mode for a cosmological run; for a periodic
box that is not cosmological, box mode when the gas fills it (gas in at least
:data:`FILLED_FRACTION` of the cells of a coarse grid of the box: SWIFT's top-level cells, else
:data:`OCCUPANCY_GRID`^3 cells), galaxy mode when the box is much larger than the gas; galaxy mode
with open boundaries. ``mode="galaxy"`` or ``"box"`` (``--mode``) overrides it.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import unyt

from ..io import ParticleSet
from ..io.rows import iter_slices
from ..units import to_internal

__all__ = ["Mode", "decide_mode", "MODES", "FILLED_FRACTION", "OCCUPANCY_GRID"]

MODES = ("galaxy", "box")
"""The audit's modes."""
FILLED_FRACTION = 0.5
"""A periodic box is a volume (box mode) when gas lies in at least this fraction of its cells."""
OCCUPANCY_GRID = 8
"""Cells per side of the occupancy grid of a box without SWIFT's cell table."""


@dataclass(frozen=True)
class Mode:
    """The audit's mode and why: ``mode`` ("galaxy" or "box"), ``reason`` (one sentence for the report)."""

    mode: str
    reason: str

    @property
    def box(self) -> bool:
        """Whether this is box mode."""
        return self.mode == "box"


def _occupancy(snap) -> tuple[float, str] | None:
    """(fraction of the box's cells holding gas, what the cells are), or None without a box or gas."""
    box = getattr(snap, "box_pc", None)
    if box is None:
        return None
    cells = getattr(snap, "cells", None)
    gas_cells = None if cells is None else cells.types.get("gas")
    if gas_cells is not None and len(gas_cells.counts):
        return float(np.count_nonzero(gas_cells.counts > 0)) / len(gas_cells.counts), \
            f"SWIFT's {len(gas_cells.counts)} top-level cells"
    n = OCCUPANCY_GRID
    hit = np.zeros(n ** 3, bool)
    gas = snap.gas
    if isinstance(gas, ParticleSet) and gas.filename and not gas.is_loaded("coordinates") and \
            sum(gas.counts_per_file) == len(gas):  # the whole set from the files: read the positions in slices
        scale = float(unyt.unyt_quantity(1.0, gas.units_of("coordinates")).to_value("pc"))
        for f, count in enumerate(gas.counts_per_file):
            for a, b in iter_slices(int(count)):
                hit[_cell_index(gas.read_rows("coordinates", [(f, a, b)]) * scale, box, n)] = True
    else:
        hit[_cell_index(np.asarray(to_internal(gas.coordinates, "length", "gas coordinates"), np.float64), box, n)] = True
    return float(hit.mean()), f"a {n}^3 grid of the box"


def _cell_index(x: np.ndarray, box: np.ndarray, n: int) -> np.ndarray:
    ijk = np.floor(np.mod(x, box) / box * n).astype(np.int64)
    np.clip(ijk, 0, n - 1, out=ijk)
    return (ijk[:, 0] * n + ijk[:, 1]) * n + ijk[:, 2]


def decide_mode(snap, requested: str | None = None) -> Mode:
    """Box or galaxy mode for ``snap`` (see the module docstring); ``requested`` overrides the decision.

    Examples
    --------
    >>> class Output:  # what the decision reads of a cosmological snapshot
    ...     redshift, scale_factor = 2.5, 1 / 3.5
    >>> decide_mode(Output()).reason
    'box mode: a cosmological run (z = 2.5, a = 0.2857), a volume of many haloes with no one galaxy to centre on'
    >>> decide_mode(Output(), "galaxy").mode
    'galaxy'
    """
    if requested is not None:
        return Mode(requested, f"{requested} mode as asked (--mode {requested})")
    z = getattr(snap, "redshift", None)
    if z is not None:
        a = float(getattr(snap, "scale_factor", 1.0 / (1.0 + z)))
        return Mode("box", f"box mode: a cosmological run (z = {z:.3g}, a = {a:.4g}), a volume of many haloes with no "
                    "one galaxy to centre on")
    if not getattr(snap, "periodic", False):
        return Mode("galaxy", "galaxy mode: open boundaries, one isolated system")
    occupancy = _occupancy(snap)
    if occupancy is None:
        return Mode("galaxy", "galaxy mode: no periodic box to fill")
    fraction, cells = occupancy
    if fraction >= FILLED_FRACTION:
        return Mode("box", f"box mode: the gas fills the periodic box (gas in {100 * fraction:.0f} % of {cells}), a "
                    "volume with no one galaxy to centre on")
    return Mode("galaxy", f"galaxy mode: the periodic box is much larger than the gas (gas in {100 * fraction:.1f} % of "
                f"{cells})")
