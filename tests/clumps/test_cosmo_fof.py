"""snapcheck's FoF reproduces SWIFT's and GADGET-4's own catalogues of the cosmological fixtures.

SWIFT (fixtures/swift_cosmo README, section 6): DM linked with l = 0.2 x 8/24 cMpc, strict r < l,
periodic; at least 32 DM; gas attached to the group of its closest DM particle within l.
GADGET-4 (fixtures/gadget4_cosmo README, section 4): DM linked with l = 0.2 x 10000/24 ckpc/h,
gas attached to the nearest DM particle's group (search radius from its SmoothingLength,
``fof_nearest.cc``), groups of at least 32 members of both types together.
"""

from __future__ import annotations

import h5py
import numpy as np
import pytest
import unyt

import snapcheck
from snapcheck.clumps import attach_to_nearest, fof, gadget4_search_radius, relabel_groups

SWIFT_NO_GROUP = 2147483647
SWIFT_SIZES = [384, 242, 172, 114, 102, 74, 64, 1487, 195, 186, 180, 186, 150, 116, 114, 96, 100, 81, 70]
SWIFT_DM = [177, 106, 83, 60, 54, 36, 32, 710, 92, 90, 83, 80, 72, 55, 54, 47, 42, 40, 35]
G4_GAS = [64, 66, 60, 58, 57, 43, 44, 42, 42, 39, 34, 31, 26, 25, 22, 25, 26, 26, 21, 21, 19, 21, 23, 20, 20, 18,
          19, 16, 14, 16, 14, 16]
G4_DM = [71, 67, 70, 70, 62, 64, 50, 48, 45, 47, 37, 30, 34, 32, 33, 30, 28, 28, 32, 25, 27, 25, 23, 24, 22, 21,
         20, 17, 19, 16, 18, 16]


def _partition(ids, labels):
    return sorted(tuple(sorted(ids[labels == g].tolist())) for g in np.unique(labels[labels >= 0]))


def _swift_groups(snap):
    """DM FoF (>= 32 DM) and gas attached to the closest DM particle within l, in physical units."""
    link = 0.2 * 8.0 / 24.0 * 3.08567758149e24 * snap.scale_factor * unyt.cm  # comoving l x a
    dm, gas = snap.dark_matter, snap.gas
    dm_all = fof(dm.coordinates, link, boxsize=snap.boxsize)
    dm_labels = relabel_groups(dm_all, min_members=32)
    nearest = attach_to_nearest(dm.coordinates, np.arange(len(dm)), gas.coordinates, link, boxsize=snap.boxsize)
    gas_labels = np.where(nearest >= 0, dm_labels[np.maximum(nearest, 0)], -1)
    return dm_all, dm_labels, gas_labels


def test_swift_fof_reproduces_the_in_run_catalogue_at_z_2_5(fixture_file):
    snap = snapcheck.open(fixture_file("swift_cosmo/snap_0003/snap_0003.hdf5"))
    _, dm_labels, gas_labels = _swift_groups(snap)
    for ps, labels in ((snap.dark_matter, dm_labels), (snap.gas, gas_labels)):
        ref = ps.fof_group_ids.d.astype(np.int64)
        ref[ref == SWIFT_NO_GROUP] = -1
        assert _partition(ps.particle_ids.d, labels) == _partition(ps.particle_ids.d, ref)
    assert (dm_labels >= 0).sum() == 1948 and (gas_labels >= 0).sum() == 2165  # README
    with h5py.File(fixture_file("swift_cosmo/fof_output_0003.hdf5"), "r") as fh:
        assert int(fh["Header"].attrs["NumGroups_Total"][0]) == 19
        sizes = fh["Groups/Sizes"][...]
        masses = fh["Groups/Masses"][...]
    assert sizes.tolist() == SWIFT_SIZES
    n_groups = dm_labels.max() + 1
    mine = sorted(((dm_labels == g).sum() + (gas_labels == g).sum(), (dm_labels == g).sum()) for g in range(n_groups))
    assert mine == sorted(zip(SWIFT_SIZES, SWIFT_DM, strict=True))
    # the largest group: 710 DM + 777 gas, Masses = 104.42927 x 1e10 Msun
    big = 0
    mass = snap.dark_matter.masses[dm_labels == big].sum() + snap.gas.masses[gas_labels == big].sum()
    assert ((dm_labels == big).sum(), (gas_labels == big).sum()) == (710, 777)
    assert float(mass.to_value("g")) / 1.98841e43 == pytest.approx(104.42927, rel=1e-6)
    assert float(mass.to_value("g")) / 1.98841e43 == pytest.approx(masses.max(), rel=1e-6)
    # min_group_size counts DM only: the smallest kept group has exactly 32 DM
    assert min(SWIFT_DM) == 32 == min(np.bincount(dm_labels[dm_labels >= 0]))


def test_swift_fof_finds_no_group_at_z_9(fixture_file):
    snap = snapcheck.open(fixture_file("swift_cosmo/snap_0000/snap_0000.0.hdf5"))
    dm_all, dm_labels, gas_labels = _swift_groups(snap)
    assert np.bincount(dm_all).max() == 22  # README: the largest DM group has 22 members, below 32
    assert (dm_labels >= 0).sum() == 0 and (gas_labels >= 0).sum() == 0
    assert np.all(snap.dark_matter.fof_group_ids.d == SWIFT_NO_GROUP)
    assert np.all(snap.gas.fof_group_ids.d == SWIFT_NO_GROUP)
    with h5py.File(fixture_file("swift_cosmo/fof_output_0000.hdf5"), "r") as fh:
        assert int(fh["Header"].attrs["NumGroups_Total"][0]) == 0


def test_gadget4_fof_reproduces_the_catalogue_exactly(fixture_file):
    snap = snapcheck.open(fixture_file("gadget4_cosmo/snapdir_003/snapshot_003.0.hdf5"))
    a, h = snap.scale_factor, snap.little_h
    link = 0.2 * 10000.0 / 24.0 * a / h * 3.085678e21 * unyt.cm  # 83.3333 ckpc/h (GADGET's kpc)
    dm, gas = snap.dark_matter, snap.gas
    dm_labels = fof(dm.coordinates, link, boxsize=snap.boxsize)
    radius = gadget4_search_radius(gas.kernel_support, link)
    gas_labels = attach_to_nearest(dm.coordinates, dm_labels, gas.coordinates, radius, boxsize=snap.boxsize)
    final = relabel_groups(np.concatenate([gas_labels, dm_labels]), min_members=32)
    g_lab, d_lab = final[:len(gas)], final[len(gas):]
    tables = []
    for i in (0, 1):
        with h5py.File(fixture_file(f"gadget4_cosmo/groups_003/fof_tab_003.{i}.hdf5"), "r") as fh:
            tables.append((fh["Group/GroupLenType"][...], fh["Group/GroupMass"][...], int(fh["Header"].attrs["Ngroups_Total"])))
    length_type = np.concatenate([t[0] for t in tables])
    group_mass = np.concatenate([t[1] for t in tables])
    assert tables[0][2] == 32 and len(length_type) == 32
    assert length_type[:, 0].tolist() == G4_GAS and length_type[:, 1].tolist() == G4_DM
    assert final.max() + 1 == 32
    # membership: the snapshot is in group order, GroupOffsetType indexes the concatenated files
    offsets = np.vstack([np.zeros((1, length_type.shape[1]), np.int64), np.cumsum(length_type, axis=0)[:-1]])
    for g in range(32):
        rows_gas = np.arange(offsets[g, 0], offsets[g, 0] + length_type[g, 0])
        rows_dm = np.arange(offsets[g, 1], offsets[g, 1] + length_type[g, 1])
        labels = set(g_lab[rows_gas].tolist()) | set(d_lab[rows_dm].tolist())
        assert len(labels) == 1 and -1 not in labels, g
        mine = labels.pop()
        assert ((g_lab == mine).sum(), (d_lab == mine).sum()) == tuple(length_type[g, :2])
        mass = gas.masses[g_lab == mine].sum() + dm.masses[d_lab == mine].sum()
        assert float(mass.to_value("g")) * h / 1.989e43 == pytest.approx(group_mass[g], rel=1e-12)
    assert min(np.bincount(final[final >= 0])) == 32 and min(G4_DM) == 16  # the cut counts gas and DM together
