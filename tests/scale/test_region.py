"""A sphere or box: only the overlapping cells' chunks run, ghosts from the whole snapshot."""

import numpy as np
import pytest
import unyt
from snapcheck_testing.scale import TIGHT, by_id

from snapcheck.errors import InvalidParameterError
from snapcheck.geometry import make_region
from snapcheck.scale import chunked_density, region_chunks


def test_sphere_across_periodic_corner(swift_plan, swift_reference):
    region = make_region(centre=unyt.unyt_array([0.0, 0.0, 0.0], "kpc"), radius=600 * unyt.pc)
    assert "radius 0.6 kpc" in region.describe()
    sub = region_chunks(swift_plan, region)
    assert len(sub) == 8  # the corner sphere touches the 8 corner chunks through the periodic boundary
    assert sum(len(c.cells) for c in sub.chunks) < 64
    res = chunked_density(sub, tolerance=TIGHT)
    ids = np.concatenate([r.particle_ids for r in res])
    H = np.concatenate([r.kernel_support for r in res])
    snap = swift_reference["snap"]
    pos = snap.gas.coordinates.to_value("pc")
    inside = region.contains(pos, swift_plan.box)
    ref_ids = swift_reference["ids"]
    assert np.all(np.isin(ref_ids[inside], ids))  # every particle inside was solved
    ids, H = by_id(ids, H)
    rids, rH = by_id(ref_ids, swift_reference["tight"].kernel_support.to_value("pc"))
    rH = rH[np.isin(rids, ids)]
    assert np.max(np.abs(H / rH - 1)) < 1e-12


def test_box_region_and_errors(swift_plan):
    region = make_region(box=(unyt.unyt_array([4.0, 4.0, 4.0], "kpc"), unyt.unyt_array([6000.0, 6000.0, 6000.0], "pc")))
    sub = region_chunks(swift_plan, region)
    assert 1 <= len(sub) <= 8
    with pytest.raises(InvalidParameterError):
        make_region(centre=[0, 0, 0] * unyt.kpc)
    with pytest.raises(InvalidParameterError):
        make_region(box=([1, 1, 1] * unyt.kpc, [0, 0, 0] * unyt.kpc))
    with pytest.raises(InvalidParameterError):  # bare numbers carry no unit
        make_region(centre=[0, 0, 0], radius=1.0)
