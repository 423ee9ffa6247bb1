"""A SWIFT virtual file whose ranks wrote no particles (empty member files) is read, in memory and chunked.

SWIFT writes one member per MPI rank; a rank without gas writes an empty member that no virtual
dataset maps, while ``/Cells/Files`` still counts in the ranks' numbering.
"""

import h5py
import numpy as np
import pytest
import unyt

import snapcheck
from snapcheck.io.cells import virtual_members
from snapcheck.io.write import write_swift


@pytest.fixture(scope="module")
def two_clouds(tmp_path_factory):
    rng = np.random.default_rng(1)
    n = 2000
    pos = np.concatenate([rng.uniform(0.0, 0.9, (n // 2, 3)), rng.uniform(3.1, 3.9, (n // 2, 3))])
    gas = {"coordinates": unyt.unyt_array(pos, "kpc"), "masses": unyt.unyt_array(np.full(n, 1e5), "Msun"),
           "smoothing_lengths": unyt.unyt_array(np.full(n, 0.05), "kpc"),
           "densities": unyt.unyt_array(np.full(n, 1e7), "Msun/kpc**3"),
           "internal_energies": unyt.unyt_array(np.full(n, 100.0), "km**2/s**2"),
           "particle_ids": unyt.unyt_array(np.arange(n), "dimensionless")}
    path = tmp_path_factory.mktemp("virtual") / "snap_0000.hdf5"
    write_swift(path, boxsize=4 * unyt.kpc, time=10 * unyt.Myr, gas=gas, softening=50 * unyt.pc, h_min_ratio=0.1,
                cells=4, nfiles=8, virtual=True)
    return path


def test_the_members_are_every_rank_also_the_empty_ones(two_clouds):
    counts = [int(h5py.File(two_clouds.parent / f"snap_0000.{r}.hdf5", "r")["Header"].attrs["NumPart_ThisFile"][0])
              for r in range(8)]
    assert counts == [1000, 0, 0, 0, 0, 0, 0, 1000]  # ranks 1-6 hold no gas
    members = virtual_members(two_clouds)
    assert [p.rsplit("/", 1)[-1] for p in members] == [f"snap_0000.{r}.hdf5" for r in range(8)]


def test_in_memory_and_chunked_audits_read_both_clouds(two_clouds):
    snap = snapcheck.open(two_clouds)
    assert len(snap.files) == 8 and snap.particle_counts["gas"] == 2000
    a = snapcheck.audit(str(two_clouds), quick=True).snapshots[0]
    b = snapcheck.audit(str(two_clouds), quick=True, memory_limit="2GB", min_chunks=4, workers=1).snapshots[0]
    assert a.gas.count == b.gas.count == 2000 and b.engine["chunks"] >= 2
    assert a.gas.zone_mass_Msun("recomputed") == b.gas.zone_mass_Msun("recomputed")
