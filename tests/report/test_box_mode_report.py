"""A box-mode audit without stars draws its zone-gas map at the box's scale (the empty star map sets no radius)."""

import pytest

import snapcheck
from snapcheck.report.figures import make_figures, map_radius


def test_the_zone_gas_map_of_a_gas_box_spans_the_box(fixture_file):
    path = fixture_file("swift/coldbox_hmin_large_0004.hdf5")
    result = snapcheck.audit(path, quick=True)
    s = result.snapshots[0]
    assert s.mode == "box" and s.clumps.n_stars == 0
    half_side = 0.5 * float(snapcheck.open(path).box_pc[0])
    assert map_radius(result.snapshots) == pytest.approx(half_side, rel=1e-9)  # 1839.87 pc, not the 25 kpc star map
    figs = make_figures(result)
    assert "0_zone_gas" in figs and "0_stars" not in figs
    assert s.figure_data.zone_map["mass_Msun"] == pytest.approx(s.gas.zone_mass_Msun("recomputed"), rel=1e-12)
