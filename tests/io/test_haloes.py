"""Halo catalogues on the codes' own outputs: every group's members are the code's own, in physical units.

Sources of truth: SWIFT's ``fof_output_0003.hdf5`` (``Groups/Sizes``, DM counts from the
fixtures/swift_cosmo README, ``FOFGroupIDs`` of every particle), GADGET-4's ``fof_tab_003.*.hdf5``
(``GroupLenType``, and snapcheck's own FoF of the snapshot, which reproduces GADGET-4's groups:
tests/clumps/test_cosmo_fof.py), GADGET-4's ``GroupMassType`` for the stars of a non-cosmological
run, and a SOAP-layout catalogue written from SWIFT's groups (tests/snapcheck_testing/soap.py).
"""

from __future__ import annotations

import shutil

import h5py
import numpy as np
import pytest
import unyt
from hypothesis import given
from hypothesis import strategies as st
from snapcheck_testing.soap import catalogue_index, write_soap

import snapcheck
from snapcheck.clumps import attach_to_nearest, fof, gadget4_search_radius, relabel_groups
from snapcheck.errors import InvalidParameterError, UnsupportedFormatError
from snapcheck.io.haloes import find_haloes, global_rows, halo_region, is_catalogue, member_counts, read_haloes
from snapcheck.io.rows import Rows

SWIFT_SIZES = [384, 242, 172, 114, 102, 74, 64, 1487, 195, 186, 180, 186, 150, 116, 114, 96, 100, 81, 70]
SWIFT_DM = [177, 106, 83, 60, 54, 36, 32, 710, 92, 90, 83, 80, 72, 55, 54, 47, 42, 40, 35]
PC_CM = 3.08567758149e18


@pytest.fixture(scope="module")
def swift(fixture_file):
    snap = snapcheck.open(fixture_file("swift_cosmo/snap_0003/snap_0003.hdf5"))
    path, note = find_haloes(snap)
    return snap, read_haloes(path, snap, found=note)


@pytest.fixture(scope="module")
def gadget(fixture_file):
    snap = snapcheck.open(fixture_file("gadget4_cosmo/snapdir_003"))
    path, note = find_haloes(snap)
    return snap, read_haloes(path, snap, found=note)


def test_swift_catalogue_is_found_beside_the_snapshot_by_swifts_naming(swift, fixture_file):
    snap, cat = swift
    assert cat.path == str(fixture_file("swift_cosmo/fof_output_0003.hdf5").resolve())
    assert "SWIFT's naming (fof_output_0003.hdf5)" in cat.found
    assert cat.kind == "SWIFT FoF" and cat.membership == "FOFGroupIDs" and len(cat) == 19


def test_swift_group_members_are_swifts_own_sizes(swift):
    snap, cat = swift
    gas, dm = member_counts(cat, snap, "gas"), member_counts(cat, snap, "dark_matter")
    assert (gas + dm).tolist() == SWIFT_SIZES == cat.sizes.tolist()
    assert dm.tolist() == SWIFT_DM and gas.sum() == 2165  # README: 1948 DM and 2165 gas in groups
    # the particle level: a particle's label is its FOFGroupIDs entry, 2147483647 -> no group
    ref = snap.gas.fof_group_ids.d.astype(np.int64)
    labels = cat.labels(snap, "gas")
    assert np.array_equal(np.where(labels >= 0, cat.ids[np.maximum(labels, 0)], 2147483647), ref)


def test_swift_catalogue_is_in_physical_units(swift, fixture_file):
    snap, cat = swift
    a = snap.scale_factor
    with h5py.File(fixture_file("swift_cosmo/fof_output_0003.hdf5"), "r") as fh:
        centres = fh["Groups/Centres"][...] * 3.08567758149e24 * a / PC_CM  # comoving Mpc x a
        radii = fh["Groups/Radii"][...].astype(np.float64) * 3.08567758149e24 * a / PC_CM
        masses = fh["Groups/Masses"][...]
    np.testing.assert_allclose(cat.centres_pc, centres, rtol=1e-12)
    np.testing.assert_allclose(cat.radii_pc, radii, rtol=1e-12)
    big = cat.index_of(8)  # README: the largest group, 710 DM + 777 gas, Masses = 104.42927 U_M
    assert float(cat.masses_Msun[big]) * 1.98841586e33 / 1.98841e43 == pytest.approx(104.42927, rel=1e-7)
    assert float(cat.masses_Msun[big]) == pytest.approx(float(masses.max()) * 1.98841e43 / 1.98841586e33, rel=1e-12)


def test_swift_catalogue_at_z_9_has_no_group(fixture_file):
    snap = snapcheck.open(fixture_file("swift_cosmo/snap_0000/snap_0000.hdf5"))
    path, _ = find_haloes(snap)
    cat = read_haloes(path, snap)
    assert len(cat) == 0 and np.all(cat.labels(snap, "gas") == -1)


def test_gadget4_group_members_are_grouplentype(gadget, fixture_file):
    snap, cat = gadget
    assert cat.kind == "GADGET-4 FoF" and cat.membership == "offsets" and len(cat) == 32
    assert "groups_003/fof_tab_003" in cat.found
    length_type = np.concatenate([h5py.File(fixture_file(f"gadget4_cosmo/groups_003/fof_tab_003.{i}.hdf5"), "r")
                                  ["Group/GroupLenType"][...] for i in (0, 1)])
    assert member_counts(cat, snap, "gas").tolist() == length_type[:, 0].tolist()
    assert member_counts(cat, snap, "dark_matter").tolist() == length_type[:, 1].tolist()
    assert cat.sizes.tolist() == length_type.sum(axis=1).tolist()


def test_gadget4_offsets_membership_is_the_fof_of_the_snapshot(gadget):
    # GADGET-4 writes the snapshot in group order: the offsets' members are the groups of a FoF
    # of the particles themselves (DM linked, gas attached, >= 32 of both; tests/clumps/test_cosmo_fof.py)
    snap, cat = gadget
    a, h = snap.scale_factor, snap.little_h
    link = 0.2 * 10000.0 / 24.0 * a / h * 3.085678e21 * unyt.cm
    dm, gas = snap.dark_matter, snap.gas
    dm_labels = fof(dm.coordinates, link, boxsize=snap.boxsize)
    gas_labels = attach_to_nearest(dm.coordinates, dm_labels, gas.coordinates,
                                   gadget4_search_radius(gas.kernel_support, link), boxsize=snap.boxsize)
    final = relabel_groups(np.concatenate([gas_labels, dm_labels]), min_members=32)
    mine = np.concatenate([cat.labels(snap, "gas"), cat.labels(snap, "dark_matter")])
    pairs = {(int(x), int(y)) for x, y in zip(final, mine, strict=True)}
    assert len({p[0] for p in pairs}) == len(pairs) == 33  # 32 groups + no group, one to one
    assert (-1, -1) in pairs


def test_gadget4_catalogue_units_are_from_its_parameters_and_header(gadget, fixture_file):
    snap, cat = gadget
    with h5py.File(fixture_file("gadget4_cosmo/groups_003/fof_tab_003.0.hdf5"), "r") as fh:
        pos, mass = fh["Group/GroupPos"][0], fh["Group/GroupMass"][0]
        a, h = float(fh["Header"].attrs["Time"]), float(fh["Parameters"].attrs["HubbleParam"])
    # README: the largest group, GroupMass 43.07295 (1e10 Msun/h), GroupPos (5868.805, 7030.336, 5436.879) ckpc/h
    assert mass == pytest.approx(43.07295, rel=1e-6)
    np.testing.assert_allclose(cat.centres_pc[0], pos * 3.085678e21 * a / h / 3.0856775814913673e18, rtol=1e-12)
    assert float(cat.masses_Msun[0]) == pytest.approx(mass * 1.989e43 / h / 1.98841586e33, rel=1e-12)


def test_gadget4_stars_of_a_run_with_stars_are_grouplentype_and_groupmasstype(fixture_file):
    snap = snapcheck.open(fixture_file("gadget4/runA_adiabatic_dmfof/snapshot_009.hdf5"))
    path, note = find_haloes(snap)
    assert path.endswith("fof_tab_009.hdf5") and "fof_tab_009.hdf5" in note
    cat = read_haloes(path, snap)
    with h5py.File(path, "r") as fh:
        length_type, mass_type = fh["Group/GroupLenType"][...], fh["Group/GroupMassType"][...]
    labels = cat.labels(snap, "stars")
    assert np.bincount(labels[labels >= 0], minlength=len(cat)).tolist() == length_type[:, 4].tolist()
    star_mass = np.bincount(labels[labels >= 0], weights=snap.stars.masses.to_value("g")[labels >= 0],
                            minlength=len(cat)) / 1.989e43  # not cosmological: no h in the masses
    np.testing.assert_allclose(star_mass, mass_type[:, 4], rtol=1e-10)


@given(st.lists(st.integers(0, 13823), min_size=1, max_size=200, unique=True), st.integers(1, 7))
def test_labels_of_any_rows_are_those_of_every_row(swift, gadget, picks, n_ranges):
    # a chunk's rows (sorted picks per file, or contiguous ranges) get the labels of the same rows of the whole
    for snap, cat in (swift[:2], gadget[:2]):
        info = snap.metadata.particle_types["gas"]
        whole = cat.labels(snap, "gas")
        start = np.concatenate([[0], np.cumsum(info.counts)])
        rows = Rows()
        for f in range(len(info.counts)):
            mine = sorted(p - start[f] for p in picks if start[f] <= p < start[f + 1])
            rows = rows + Rows.from_picks(f, mine)
        assert np.array_equal(cat.labels(snap, "gas", rows), whole[global_rows(rows, info.counts)])
        edges = np.linspace(0, info.counts[0], n_ranges + 1).astype(int)
        ranges = Rows.from_ranges([(0, a, b) for a, b in zip(edges[:-1], edges[1:], strict=True)])
        assert np.array_equal(cat.labels(snap, "gas", ranges), whole[: info.counts[0]])


def test_a_catalogue_of_another_output_is_refused(fixture_file):
    snap = snapcheck.open(fixture_file("swift_cosmo/snap_0003/snap_0003.hdf5"))
    with pytest.raises(InvalidParameterError, match="catalogue of another output.*a = 0.285714, z = 2.5"):
        read_haloes(fixture_file("swift_cosmo/fof_output_0000.hdf5"), snap)
    with pytest.raises(UnsupportedFormatError, match="not a halo catalogue"):
        read_haloes(fixture_file("swift_cosmo/snap_0003/snap_0003.0.hdf5"), snap)
    # snapcheck.open still refuses a catalogue, with its hint
    with pytest.raises(UnsupportedFormatError, match="group catalogue"):
        snapcheck.open(fixture_file("swift_cosmo/fof_output_0003.hdf5"))
    assert is_catalogue(fixture_file("swift_cosmo/fof_output_0003.hdf5"))
    assert not is_catalogue(fixture_file("swift_cosmo/snap_0003/snap_0003.0.hdf5"))


def test_halo_region_holds_every_member_and_is_the_farthest_one(swift):
    snap, cat = swift
    region = halo_region(cat, snap, 8)
    members = [snap[t].coordinates.to_value("pc")[cat.labels(snap, t) == cat.index_of(8)] for t in ("gas", "dark_matter")]
    x = np.concatenate(members)
    assert region.contains(x, snap.box_pc).all()
    d = x - region.centre
    d -= snap.box_pc * np.round(d / snap.box_pc)
    far = np.sqrt((d**2).sum(axis=1)).max()
    # SWIFT's Radii is the farthest member from the centre: the region is that sphere
    assert region.radius == pytest.approx(max(far, float(cat.radii_pc[cat.index_of(8)])), rel=1e-6)
    with pytest.raises(InvalidParameterError, match="no such halo.*IDs 1..19"):
        halo_region(cat, snap, 99)


@pytest.fixture(scope="module")
def soap_dir(tmp_path_factory, fixture_file):
    d = tmp_path_factory.mktemp("soap")
    members = [fixture_file(f"swift_cosmo/snap_0003/snap_0003.{i}.hdf5") for i in (0, 1)]
    return d, write_soap(d, members, fixture_file("swift_cosmo/fof_output_0003.hdf5"))


def test_soap_membership_files_give_soaps_bound_counts(soap_dir, swift):
    d, path = soap_dir
    snap, fof_cat = swift
    cat = read_haloes(path, snap)
    assert cat.kind == "SOAP" and cat.membership == "membership files" and len(cat.member_files) == 2
    assert cat.ids.tolist() == catalogue_index(fof_cat.ids).tolist()
    with h5py.File(path, "r") as fh:
        n_gas, n_dm = fh["BoundSubhalo/NumberOfGasParticles"][...], fh["BoundSubhalo/NumberOfDarkMatterParticles"][...]
    assert member_counts(cat, snap, "gas").tolist() == n_gas.tolist()
    assert member_counts(cat, snap, "dark_matter").tolist() == n_dm.tolist()
    assert (n_gas + n_dm).tolist() == SWIFT_SIZES
    assert np.array_equal(cat.labels(snap, "gas"), fof_cat.labels(snap, "gas"))  # the same haloes, in order
    np.testing.assert_allclose(cat.centres_pc, fof_cat.centres_pc, rtol=1e-12)


def test_soap_without_membership_files_uses_an_aperture_nearest_centre_wins(soap_dir, swift, tmp_path):
    d, path = soap_dir
    snap, _ = swift
    lone = tmp_path / "halo_properties_0003.hdf5"
    shutil.copy(path, lone)
    with h5py.File(lone, "r+") as fh:
        fh["Parameters"].attrs["membership_filename"] = "nowhere/membership_0003.{file_nr}.hdf5"
    for aperture, expect in ((None, "SORadius"), (150e3, "150 kpc")):
        cat = read_haloes(lone, snap, aperture_pc=aperture)
        assert cat.membership == "aperture" and expect in cat.sources["membership"]
        x = snap.gas.coordinates.to_value("pc")
        d2 = np.stack([((lambda v: v - snap.box_pc * np.round(v / snap.box_pc))(x - c) ** 2).sum(axis=1)
                       for c in cat.centres_pc], axis=1)
        inside = d2 <= cat.aperture_pc[None, :] ** 2
        brute = np.where(inside.any(axis=1), np.argmin(np.where(inside, d2, np.inf), axis=1), -1)
        assert np.array_equal(cat.labels(snap, "gas"), brute)
        assert (brute >= 0).sum() > 0


def test_a_soap_membership_file_is_not_a_catalogue(soap_dir, swift):
    d, _ = soap_dir
    with pytest.raises(UnsupportedFormatError, match="SOAP membership file; give the halo_properties file"):
        read_haloes(d / "membership_0003" / "membership_0003.0.hdf5", swift[0])


def _subfind_copy(fixture_file, out):
    """GADGET-4's fof_tab_003 as one fof_subhalo_tab file with SUBFIND's Subhalo layout (fof_io.cc names):
    each group's first subhalo holds the first half of its rows of each type, the second the rest but 3."""
    groups = {}
    for i in (0, 1):
        with h5py.File(fixture_file(f"gadget4_cosmo/groups_003/fof_tab_003.{i}.hdf5"), "r") as fh:
            header, params = dict(fh["Header"].attrs), dict(fh["Parameters"].attrs)
            for k in ("GroupLenType", "GroupOffsetType", "GroupPos", "GroupMass", "GroupLen"):
                groups.setdefault(k, []).append(fh[f"Group/{k}"][...])
    g = {k: np.concatenate(v) for k, v in groups.items()}
    first = g["GroupLenType"] // 2
    second = np.maximum(g["GroupLenType"] - first - 3, 0)
    len_type = np.stack([first, second], axis=1).reshape(-1, 6)
    off_type = np.stack([g["GroupOffsetType"], g["GroupOffsetType"] + first], axis=1).reshape(-1, 6)
    n = len(len_type)
    with h5py.File(out, "w") as fh:
        header.update(NumFiles=np.int32(1), Ngroups_ThisFile=np.uint64(len(g["GroupLen"])),
                      Nsubhalos_Total=np.uint64(n), Nsubhalos_ThisFile=np.uint64(n))
        fh.create_group("Header").attrs.update(header)
        fh.create_group("Parameters").attrs.update(params)
        for k, v in g.items():
            fh[f"Group/{k}"] = v
        fh["Subhalo/SubhaloLenType"] = len_type.astype(np.int32)
        fh["Subhalo/SubhaloOffsetType"] = off_type.astype(np.int64)
        fh["Subhalo/SubhaloLen"] = len_type.sum(axis=1).astype(np.int32)
        fh["Subhalo/SubhaloPos"] = np.repeat(g["GroupPos"], 2, axis=0)
        fh["Subhalo/SubhaloMass"] = np.repeat(g["GroupMass"], 2) / 2
        fh["Subhalo/SubhaloGroupNr"] = np.repeat(np.arange(len(g["GroupLen"])), 2).astype(np.int64)
        fh["Subhalo/SubhaloHalfmassRad"] = np.full(n, 10.0)
    return len_type, g["GroupLenType"]


def test_gadget4_subfind_subhaloes_and_their_groups(gadget, fixture_file, tmp_path):
    snap, _ = gadget
    path = tmp_path / "fof_subhalo_tab_003.hdf5"
    sub_len, group_len = _subfind_copy(fixture_file, path)
    subs = read_haloes(path, snap)
    assert subs.kind == "GADGET-4 SUBFIND" and subs.level == "subhaloes" and len(subs) == 64
    assert member_counts(subs, snap, "gas").tolist() == sub_len[:, 0].tolist()
    assert member_counts(subs, snap, "dark_matter").tolist() == sub_len[:, 1].tolist()
    assert subs.host_ids.tolist() == np.repeat(np.arange(32), 2).tolist()
    # the particles of a group in no subhalo (its last 3 rows of each type) are outside every subhalo
    assert (subs.labels(snap, "gas") >= 0).sum() == sub_len[:, 0].sum() < group_len[:, 0].sum()
    groups = read_haloes(path, snap, level="groups")
    assert groups.level == "groups" and member_counts(groups, snap, "gas").tolist() == group_len[:, 0].tolist()
