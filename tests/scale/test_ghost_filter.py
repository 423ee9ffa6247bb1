"""Per-cell density ghost layers at particle level (scale.ghosts.near_owned_cells): every needed ghost, fewer reads."""

import numpy as np

from snapcheck.scale.ghosts import near_owned_cells, read_chunk


def _per_cell_widths(plan, chunk):
    hmax = plan.table.types["gas"].hmax
    return np.maximum(hmax[np.asarray(chunk.cells)] * 1.1, 1e-9)


def test_per_cell_layer_holds_every_particle_each_owned_cell_reaches(swift_plan, swift_reference):
    """Brute force: every gas particle within its cell's width of an owned particle is read."""
    plan = swift_plan
    pos = swift_reference["snap"].gas.coordinates.to_value("pc")
    ids = swift_reference["ids"]
    box = plan.box
    fewer = 0
    for chunk in plan.chunks[::5]:
        widths = _per_cell_widths(plan, chunk)
        data = read_chunk(plan, chunk, "gas", ["coordinates", "particle_ids"], widths)
        n_own = data.n_owned
        if n_own == 0:
            continue
        got = set(data.columns["particle_ids"].tolist())
        width_of = dict(zip(np.asarray(chunk.cells).tolist(), widths.tolist(), strict=True))
        cell_of = data.owned_cells
        own = data.columns["coordinates"][:n_own]
        for k in range(0, n_own, max(1, n_own // 40)):
            d = pos - own[k]
            d -= box * np.round(d / box)
            w = width_of[int(cell_of[k])]
            assert set(ids[np.einsum("ij,ij->i", d, d) < w * w].tolist()) <= got
        # the same layer with the chunk's largest width everywhere reads more
        wide = read_chunk(plan, chunk, "gas", ["coordinates"], float(widths.max()))
        fewer += wide.n_read > data.n_read
    assert fewer > 0  # the per-cell filter drops ghosts that only the widest cell's layer would reach


def test_near_owned_cells_minimum_image():
    """A ghost across the periodic boundary from an owned cell is near it; one far inside the box is not."""
    from snapcheck.scale.cells import CellTable, TypeCells

    lo = np.array([[0.0, 0.0, 0.0], [9.5, 0.0, 0.0], [2.5, 2.5, 2.5]])
    hi = np.array([[1.0, 1.0, 1.0], [10.0, 1.0, 1.0], [3.5, 3.5, 3.5]])
    tc = TypeCells(group="PartType0", counts=np.array([10, 10, 10]), lo=lo, hi=hi)
    table = CellTable(dims=np.array([3, 1, 1]), origin=np.zeros(3), size=np.array([10 / 3, 10.0, 10.0]),
                      ijk=np.array([[0, 0, 0], [2, 0, 0], [1, 0, 0]]), types={"gas": tc}, source="cells")
    box = np.array([10.0, 10.0, 10.0])
    x = np.array([[9.8, 0.5, 0.5], [9.6, 0.5, 0.5], [3.0, 3.0, 3.0]])  # 0.2 and 0.4 across the boundary (any length unit)
    rows = np.array([1, 1, 2])
    keep = near_owned_cells(table, "gas", np.array([0]), np.array([0.3]), rows, x, box)
    assert keep.tolist() == [True, False, False]
    assert not near_owned_cells(table, "gas", np.array([0]), np.array([0.3]), rows, x, None).any()
