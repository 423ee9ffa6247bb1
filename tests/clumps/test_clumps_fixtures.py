"""FoF groups against the real SWIFT and Gadget-4 FoF outputs in fixtures/ (conftest ``fixture_file``).

Source of truth: the fixture READMEs (SWIFT: friends if r < l, minimum image, groups of at least
the minimum size numbered from 1, the rest 2147483647; Gadget-4: l = 0.0625 kpc = 0.2 x the mean
DM/gas separation, at least 32 members, snapshot stored in group order). Groups are compared as
partitions of ParticleIDs, which is exact: no tolerance.
"""

from __future__ import annotations

import h5py
import numpy as np
import pytest
import unyt

import snapcheck
from snapcheck.clumps import attach_to_nearest, find_clumps, fof, gadget4_search_radius, relabel_groups
from snapcheck.errors import FieldNotFoundError

SWIFT_NO_GROUP = 2147483647


def _partition(ids, labels):
    return {frozenset(ids[labels == g].tolist()) for g in np.unique(labels[labels >= 0])}


def _swift_particles(path, ptype):
    with h5py.File(path, "r") as h:
        kpc = float(h["Units"].attrs["Unit length in cgs (U_L)"][0]) / float(unyt.unyt_quantity(1.0, "kpc").to("cm"))
        x = h[f"{ptype}/Coordinates"][:] * kpc
        ids = h[f"{ptype}/ParticleIDs"][:]
        groups = h[f"{ptype}/FOFGroupIDs"][:]
        box = h["Header"].attrs["BoxSize"] * kpc
    return unyt.unyt_array(x, "kpc"), ids, groups, unyt.unyt_array(box, "kpc")


@pytest.mark.parametrize("name, ptype, link_kpc, n_min, sizes", [
    # README: 28 groups, 5,208 particles, largest 673
    ("recompute_hmin_small_0000.hdf5", "PartType0", 0.01, 32, None),
    # README: 7 groups of 392, 192, 99, 49, 28, 20, 10
    ("clumps_stars_gas_0002.hdf5", "PartType4", 0.05, 10, [392, 192, 99, 49, 28, 20, 10]),
])
def test_fof_reproduces_swift_fof_group_ids_exactly(name, ptype, link_kpc, n_min, sizes, fixture_file):
    x, ids, swift_groups, box = _swift_particles(fixture_file(f"swift/{name}"), ptype)
    labels = fof(x, link_kpc * unyt.kpc, boxsize=box, min_members=n_min)
    reference = np.where(swift_groups == SWIFT_NO_GROUP, -1, swift_groups)
    assert _partition(ids, labels) == _partition(ids, reference)
    found = np.bincount(labels[labels >= 0])
    if sizes is None:
        assert (found.size, found.sum(), found.max()) == (28, 5208, 673)
    else:
        assert found.tolist() == sizes            # numbered by decreasing size, like SWIFT
    # SWIFT numbers groups by size from 1; equal sizes may come in any order
    assert np.all(np.diff(found) <= 0)


def test_gas_fof_group_crosses_the_periodic_boundary(fixture_file):
    x, ids, _, box = _swift_particles(fixture_file("swift/recompute_hmin_small_0000.hdf5"), "PartType0")
    labels = fof(x, 10 * unyt.pc, boxsize=box, min_members=32)
    xk = x.to_value("kpc")
    crossing = [g for g in range(labels.max() + 1) if np.ptp(xk[labels == g], axis=0).max() > 0.5 * box[0].v]
    assert crossing, "the README promises a group across the periodic boundary"
    open_labels = fof(x, 10 * unyt.pc, boxsize=None, min_members=32)
    assert _partition(ids, open_labels) != _partition(ids, labels)


def test_find_clumps_matches_swift_fof_catalogue(fixture_file):
    """Sizes, masses, centres of mass and radii of fof_clumps_stars_gas_0002.hdf5."""
    with h5py.File(fixture_file("swift/fof_clumps_stars_gas_0002.hdf5"), "r") as h:
        sizes = h["Groups/Sizes"][:]
        u_m = float(h["Units"].attrs["Unit mass in cgs (U_M)"][0])
        masses = unyt.unyt_array(h["Groups/Masses"][:] * u_m, "g").to_value("Msun")
        centres = h["Groups/Centres"][:] * 1e3           # kpc -> pc
        radii = h["Groups/Radii"][:] * 1e3               # largest member distance from the centre
    snapshot = fixture_file("swift/clumps_stars_gas_0002.hdf5")
    x, ids, _, box = _swift_particles(snapshot, "PartType4")
    with h5py.File(snapshot, "r") as h:
        m = unyt.unyt_array(h["PartType4/Masses"][:].astype(np.float64) * u_m, "g").to("Msun")
    stars = {"coordinates": x, "masses": m, "particle_ids": ids}
    cat = find_clumps(stars, 50 * unyt.pc, 10, boxsize=box, include_initial=True)
    order = np.argsort(-sizes, kind="stable")
    assert cat["members"].tolist() == sizes[order].tolist()
    np.testing.assert_allclose(cat["mass_Msun"], masses[order], rtol=1e-6)
    np.testing.assert_allclose(cat[["x_pc", "y_pc", "z_pc"]].to_numpy(), centres[order], rtol=0, atol=1e-6)
    np.testing.assert_allclose(cat["max_extent_pc"], radii[order], rtol=1e-6)    # float32 in the file


def test_find_clumps_on_snapshot_refuses_stars_without_birth_times(fixture_file):
    snap = snapcheck.open(fixture_file("swift/clumps_stars_gas_0002.hdf5"))
    with pytest.raises(FieldNotFoundError, match="include_initial=True"):
        find_clumps(snap.stars, 50 * unyt.pc, 10, boxsize=snap.boxsize)
    cat, labels = find_clumps(snap.stars, 50 * unyt.pc, 10, boxsize=snap.boxsize, include_initial=True,
                              return_labels=True)
    assert cat["members"].tolist() == [392, 192, 99, 49, 28, 20, 10]
    swift = np.asarray(snap.stars.fof_group_ids)
    ids = np.asarray(snap.stars.particle_ids)
    assert _partition(ids, labels) == _partition(ids, np.where(swift == SWIFT_NO_GROUP, -1, swift))


# --------------------------------------------------------------------------------------------
# Gadget-4
# --------------------------------------------------------------------------------------------

def _gadget4(run_dir, snapshot, catalogue):
    with h5py.File(run_dir / catalogue, "r") as h:
        length_type = h["Group/GroupLenType"][:]
        offset_type = h["Group/GroupOffsetType"][:]
    parts = {}
    with h5py.File(run_dir / snapshot, "r") as h:
        box = float(h["Header"].attrs["BoxSize"])
        for t in (0, 1, 4):
            g = h[f"PartType{t}"]
            parts[t] = {"x": g["Coordinates"][:], "ids": g["ParticleIDs"][:],
                        "h": g["SmoothingLength"][:] if "SmoothingLength" in g else None}
    reference = {t: {frozenset(parts[t]["ids"][offset_type[g, t]:offset_type[g, t] + length_type[g, t]].tolist())
                     for g in range(len(length_type)) if length_type[g, t]} for t in (0, 1, 4)}
    return parts, box, length_type, reference


def test_fof_reproduces_gadget4_gas_fof_run_c(fixture_file):
    parts, box, length_type, reference = _gadget4(fixture_file("gadget4/runC_isothermal_gasfof"), "snapshot_008.hdf5", "fof_tab_008.hdf5")
    x = unyt.unyt_array(parts[0]["x"], "kpc")
    labels = fof(x, boxsize=box * unyt.kpc, min_members=32, mean_separation_fraction=0.2)
    assert _partition(parts[0]["ids"], labels) == reference[0]
    # README: 6 groups; l = 0.2 x (10 kpc)/32 = 0.0625 kpc exactly
    assert len(reference[0]) == 6
    assert np.bincount(labels[labels >= 0]).tolist() == sorted(length_type[:, 0].tolist(), reverse=True)
    assert np.array_equal(labels, fof(x, 62.5 * unyt.pc, boxsize=box * unyt.kpc, min_members=32))


def test_fof_with_attachment_reproduces_gadget4_dm_fof_run_a(fixture_file):
    """DM FoF, then gas and stars join the nearest DM particle's group (Gadget-4 fof_nearest.cc)."""
    parts, box, length_type, reference = _gadget4(fixture_file("gadget4/runA_adiabatic_dmfof"), "snapshot_009.hdf5", "fof_tab_009.hdf5")
    link = 0.0625
    dm_labels = fof(parts[1]["x"], link, boxsize=box, min_members=1)
    labels = {1: dm_labels}
    for t in (0, 4):
        h0 = parts[t]["h"] if t == 0 else np.full(len(parts[t]["ids"]), 0.1 * link)
        radius = gadget4_search_radius(h0, link)
        labels[t] = attach_to_nearest(parts[1]["x"], dm_labels, parts[t]["x"], radius, boxsize=box)
    n0, n1 = len(parts[0]["ids"]), len(parts[1]["ids"])
    final = relabel_groups(np.concatenate([labels[0], labels[1], labels[4]]), min_members=32)
    per_type = {0: final[:n0], 1: final[n0:n0 + n1], 4: final[n0 + n1:]}
    for t in (0, 1, 4):
        assert _partition(parts[t]["ids"], per_type[t]) == reference[t], f"type {t}"
    # README: 30 groups, largest 3,979 (1617 gas + 2232 DM + 130 stars)
    ngroups = final.max() + 1
    mine = sorted((tuple(int((per_type[t] == g).sum()) for t in (0, 1, 4)) for g in range(ngroups)), reverse=True)
    theirs = sorted((tuple(int(v) for v in row[[0, 1, 4]]) for row in length_type), reverse=True)
    assert mine == theirs
    assert ngroups == 30 and sum(mine[0]) == 3979


def test_snapshot_level_fof_reproduces_gadget4_catalogues(fixture_file):
    """Through snapcheck.open (physical units): l = 0.2 x mean separation, as Gadget-4 sets it."""
    run_c = fixture_file("gadget4/runC_isothermal_gasfof")
    _, _, _, reference_c = _gadget4(run_c, "snapshot_008.hdf5", "fof_tab_008.hdf5")
    snap = snapcheck.open(fixture_file("gadget4/runC_isothermal_gasfof/snapshot_008.hdf5"))
    labels = fof(snap.gas.coordinates, boxsize=snap.boxsize, min_members=32, mean_separation_fraction=0.2,
                 masses=snap.gas.masses)
    assert _partition(np.asarray(snap.gas.particle_ids), labels) == reference_c[0]

    run_a = fixture_file("gadget4/runA_adiabatic_dmfof")
    _, _, length_type, reference_a = _gadget4(run_a, "snapshot_009.hdf5", "fof_tab_009.hdf5")
    snap = snapcheck.open(fixture_file("gadget4/runA_adiabatic_dmfof/snapshot_009.hdf5"))
    dm = snap.dark_matter
    link = 0.2 * (float(np.prod(snap.boxsize.to_value("pc"))) / len(dm)) ** (1 / 3) * unyt.pc
    dm_labels = fof(dm.coordinates, link, boxsize=snap.boxsize)
    gas_r = gadget4_search_radius(snap.gas.kernel_support, link)
    star_r = gadget4_search_radius(np.full(len(snap.stars), 0.1) * link, link)
    gas = attach_to_nearest(dm.coordinates, dm_labels, snap.gas.coordinates, gas_r, boxsize=snap.boxsize)
    stars = attach_to_nearest(dm.coordinates, dm_labels, snap.stars.coordinates, star_r, boxsize=snap.boxsize)
    final = relabel_groups(np.concatenate([gas, dm_labels, stars]), min_members=32)
    n0, n1 = len(snap.gas), len(dm)
    for part, lab, t in ((snap.gas, final[:n0], 0), (dm, final[n0:n0 + n1], 1), (snap.stars, final[n0 + n1:], 4)):
        assert _partition(np.asarray(part.particle_ids), lab) == reference_a[t], f"type {t}"
