"""Box or galaxy mode from the snapshot, the clump-size floor, and regions in comoving and h-scaled units.

The issue's example: a catalogue's comoving centre (7.61786, 5.27278, 0.86730) cMpc of SWIFT's
largest group at z = 2.5 (a = 2/7; the box is 8 cMpc = 2285.7 kpc physical), radius 0.45 cMpc.
"""

from __future__ import annotations

import numpy as np
import pytest
import unyt
from hypothesis import given
from hypothesis import strategies as st
from snapcheck_testing import run_cli

import snapcheck
from snapcheck.errors import InvalidParameterError, SnapshotError
from snapcheck.geometry import length_unit, make_region, parse_region
from snapcheck.stages import default_min_members
from snapcheck.stages.mode import decide_mode

A, H = 0.28571428571428564, 0.6777  # swift_cosmo snap_0003


@pytest.mark.parametrize("text,frame", [("kpc", (0, 0)), ("cMpc", (1, 0)), ("ckpc", (1, 0)), ("Mpc/h", (0, -1)),
                                        ("cMpc/h", (1, -1)), ("ckpc/h", (1, -1)), ("cpc", (1, 0)), ("cm", (0, 0))])
def test_length_units_of_catalogues(text, frame):
    unit, got = length_unit(text)
    assert got == frame
    assert unit.dimensions == unyt.dimensions.length and str(unit) != "cpc"  # cpc: comoving pc, not centiparsec


@given(st.floats(1e-3, 1e3), st.floats(0.01, 1.0), st.floats(0.3, 1.0))
def test_a_comoving_h_scaled_sphere_is_value_times_a_over_h(r, a, h):
    region = parse_region(f"sphere=1,2,3,{r!r}cMpc/h")
    assert not region.is_physical
    phys = region.resolve(a, h)
    assert phys.is_physical and phys.frame == (0, 0)
    assert phys.radius == pytest.approx(r * 1e6 * a / h, rel=1e-12)
    np.testing.assert_allclose(phys.centre, np.array([1, 2, 3]) * 1e6 * a / h, rtol=1e-12)


def test_region_frames_are_checked():
    with pytest.raises(InvalidParameterError, match="one frame"):
        make_region(centre="1,2,3cMpc", radius="100kpc")
    with pytest.raises(InvalidParameterError, match="no Hubble parameter"):
        parse_region("sphere=1,1,1,1Mpc/h").resolve(1.0, None)
    with pytest.raises(InvalidParameterError, match="not physical"):
        parse_region("sphere=1,1,1,1cMpc").contains(np.zeros((1, 3)))
    r = make_region(centre=[1, 2, 3] * unyt.Mpc, radius=0.1 * unyt.Mpc, comoving=True)
    assert r.frame == (1, 0) and r.resolve(0.5, None).radius == pytest.approx(5e4)
    assert parse_region("halo=8").halo == 8 and parse_region("box=0,0,0,1,1,1ckpc").frame == (1, 0)


def test_the_issues_comoving_region_finds_the_largest_group(fixture_file):
    path = fixture_file("swift_cosmo/snap_0003/snap_0003.hdf5")
    s = snapcheck.audit(path, region="sphere=7.61786,5.27278,0.86730,0.45cMpc", quick=True).snapshots[0]
    assert s.engine["region"].startswith("sphere centre (2176.53, 1506.51, 247.8) kpc, radius 128.571 kpc")
    assert "0.45 cMpc at a = 0.285714" in s.engine["region"]
    row = s.haloes.table.set_index("halo_id").loc[8]
    assert row["zone_mass_recomputed_Msun"] > 0.5 * s.gas.zone_mass_Msun("recomputed")
    # the same sphere in physical units, by hand: the same audit
    c = [float(v) for v in np.array([7.61786, 5.27278, 0.86730]) * A * 1e3]
    t = snapcheck.audit(path, region=f"sphere={c[0]!r},{c[1]!r},{c[2]!r},{0.45 * A * 1e3!r}kpc", quick=True).snapshots[0]
    assert t.gas.count == s.gas.count and t.gas.zone_mass_Msun("recomputed") == pytest.approx(s.gas.zone_mass_Msun("recomputed"))


def test_a_physical_region_that_misses_says_where_the_particles_are(fixture_file):
    path = fixture_file("swift_cosmo/snap_0003/snap_0003.hdf5")
    with pytest.raises(SnapshotError, match=r"periodic box \[0, 2285.71\] kpc physical at z = 2.5 \(a = 0.2857\); "
                                            "a comoving position needs a comoving unit"):
        snapcheck.audit(path, region="sphere=1000,1000,1000,0.01kpc", quick=True)


def test_halo_region_audits_that_halos_sphere(fixture_file):
    path = fixture_file("swift_cosmo/snap_0003/snap_0003.hdf5")
    s = snapcheck.audit(path, region="halo=8", quick=True).snapshots[0]
    assert "halo 8 of fof_output_0003.hdf5" in s.engine["region"]
    row = s.haloes.table.set_index("halo_id").loc[8]
    assert row["gas_count"] == 777  # every member is inside the halo's sphere
    with pytest.raises(InvalidParameterError, match="no such halo"):
        snapcheck.audit(path, region="halo=123", quick=True)
    with pytest.raises(InvalidParameterError, match="needs a halo catalogue"):
        snapcheck.audit(path, region="halo=8", haloes=False, quick=True)


@pytest.mark.parametrize("relative,mode,why", [
    ("swift_cosmo/snap_0003/snap_0003.hdf5", "box", "a cosmological run (z = 2.5, a = 0.2857)"),
    ("gadget4_cosmo/snapdir_000", "box", "a cosmological run (z = 9.02, a = 0.09981)"),
    ("swift/coldbox_hmin_large_0004.hdf5", "box", "the gas fills the periodic box (gas in 100 % of SWIFT's 27 top-level"),
])
def test_mode_is_decided_from_the_snapshot(fixture_file, relative, mode, why):
    m = decide_mode(snapcheck.open(fixture_file(relative)))
    assert m.mode == mode and why in m.reason


def test_a_galaxy_in_a_large_box_is_galaxy_mode_and_open_boundaries_too(tmp_path):
    from snapcheck.io.write import write_swift

    rng = np.random.default_rng(3)
    n = 2000
    x = 50.0 + rng.normal(0, 1.0, (n, 3))  # a 1 kpc blob in a 100 kpc box
    gas = {"coordinates": unyt.unyt_array(x, "kpc"), "masses": unyt.unyt_array(np.full(n, 1e5), "Msun"),
           "smoothing_lengths": unyt.unyt_array(np.full(n, 0.1), "kpc"),
           "densities": unyt.unyt_array(np.full(n, 1e7), "Msun/kpc**3"),
           "internal_energies": unyt.unyt_array(np.full(n, 1.0), "km**2/s**2"), "particle_ids": np.arange(1, n + 1)}
    for periodic, why in ((True, "much larger than the gas (gas in 1.6 % of a 8^3 grid"), (False, "open boundaries")):
        path = tmp_path / f"blob_{int(periodic)}.hdf5"
        write_swift(path, boxsize=100 * unyt.kpc, time=10 * unyt.Myr, gas=gas, softening=200 * unyt.pc,
                    h_min_ratio=0.1, periodic=periodic)
        m = decide_mode(snapcheck.open(path))
        assert m.mode == "galaxy" and why in m.reason, m.reason
    assert decide_mode(snapcheck.open(path), "box").reason == "box mode as asked (--mode box)"


def test_min_members_has_a_floor_of_ten_unless_asked():
    assert default_min_members(1e5) == 50 and default_min_members(8e5) == 18  # the paper's
    assert default_min_members(2.28e8) == 10  # the SWIFT run: 50 (m_B / 1e5)^-1/2 = 1
    assert default_min_members(2.5e6) == 10 and default_min_members(1.81e6) == 12  # EAGLE


def test_box_mode_has_no_galaxy_centre_and_says_why(fixture_file):
    s = snapcheck.audit(fixture_file("swift_cosmo/snap_0003/snap_0003.hdf5"), quick=True).snapshots[0]
    entry = s.summary()
    assert entry["mode"] == {"mode": "box", "reason": s.mode_reason} and entry["centre_pc"] is None
    assert entry["clumps"]["count_outside_centre"] is None and entry["clumps"]["min_members"] == 10
    assert not any(n.startswith("galaxy centre") for n in s.notes)
    assert any("floor of the default" in n for n in s.notes)
    g = snapcheck.audit(fixture_file("swift_cosmo/snap_0003/snap_0003.hdf5"), quick=True, mode="galaxy",
                        min_members=4).snapshots[0]
    assert g.mode == "galaxy" and g.summary()["centre_pc"] is not None and g.clumps.min_members == 4
    assert not any("floor of the default" in n for n in g.notes)


@pytest.mark.slow
def test_cli_options_for_haloes_modes_and_regions_are_checked(fixture_file, tmp_path):
    path = str(fixture_file("swift_cosmo/snap_0003/snap_0003.hdf5"))
    for args, message in ((["--mode", "disc"], "invalid choice: 'disc'"),
                          (["--region", "sphere=1,1,1,1lightyears/h"], "needs a length unit"),
                          (["--haloes", path], "not a halo catalogue"),
                          (["--haloes", str(fixture_file("swift_cosmo/fof_output_0000.hdf5"))],
                           "catalogue of another output")):
        r = run_cli(["audit", path, "--json", str(tmp_path / "s.json"), *args])
        assert r.returncode == 2 and message in r.stderr and "Traceback" not in r.stderr, (args, r.stderr)
        assert not (tmp_path / "s.json").exists()
