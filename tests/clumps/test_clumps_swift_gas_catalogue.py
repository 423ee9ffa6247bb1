"""find_clumps on SWIFT gas against SWIFT's own FoF catalogue fof_recompute_hmin_small_0000.hdf5.

fixtures/swift/README.md: SWIFT's FoF of the gas of recompute_hmin_small_0000 with an absolute
linking length of 0.01 kpc and at least 32 members: 28 groups of 5,208 particles, the largest 673,
one across the periodic boundary. The catalogue holds per group its size, mass, centre of mass
(periodic) and radius (largest member distance from the centre).
"""

import h5py
import numpy as np
import unyt

from snapcheck.clumps import find_clumps


def test_gas_clumps_match_swifts_fof_catalogue(fixture_file):
    with h5py.File(fixture_file("swift/fof_recompute_hmin_small_0000.hdf5"), "r") as h:
        sizes = h["Groups/Sizes"][:]
        u_m = float(h["Units"].attrs["Unit mass in cgs (U_M)"][0])
        masses = unyt.unyt_array(h["Groups/Masses"][:] * u_m, "g").to_value("Msun")
        centres = h["Groups/Centres"][:] * 1e3           # kpc -> pc
        radii = h["Groups/Radii"][:] * 1e3
    with h5py.File(fixture_file("swift/recompute_hmin_small_0000.hdf5"), "r") as h:
        gas = {"coordinates": unyt.unyt_array(h["PartType0/Coordinates"][:], "kpc"),
               "masses": unyt.unyt_array(h["PartType0/Masses"][:].astype(np.float64) * u_m, "g").to("Msun"),
               "particle_ids": h["PartType0/ParticleIDs"][:]}
        box = unyt.unyt_array(h["Header"].attrs["BoxSize"], "kpc")
    cat = find_clumps(gas, 10 * unyt.pc, 32, boxsize=box, include_initial=True)
    assert (len(cat), int(cat["members"].sum()), int(cat["members"].max())) == (28, 5208, 673)
    # equal sizes come in any order (SWIFT's numbering): compare rows sorted by size, then x
    ours = np.lexsort((cat["x_pc"].to_numpy(), -cat["members"].to_numpy()))
    theirs = np.lexsort((centres[:, 0], -sizes))
    cat = cat.iloc[ours]
    assert cat["members"].tolist() == sizes[theirs].tolist()
    np.testing.assert_allclose(cat["mass_Msun"], masses[theirs], rtol=1e-10)
    # periodic centres of mass, also of the group across the boundary
    np.testing.assert_allclose(cat[["x_pc", "y_pc", "z_pc"]].to_numpy(), centres[theirs], rtol=0, atol=1e-6)
    np.testing.assert_allclose(cat["max_extent_pc"], radii[theirs], rtol=1e-6)    # float32 in the file
