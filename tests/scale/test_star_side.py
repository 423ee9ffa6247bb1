"""The star side of a chunked audit (counts, shrinking-sphere centre, stellar map) equals the in-memory one.

Snapshot: a tilted, rotating exponential disc of 3e4 stars (30 % with birth time -1, from the
initial conditions) centred at x = 9.6 kpc of a periodic 10 kpc box, so that the galaxy straddles
the box edge, plus 8000 uniform gas particles; SWIFT, 4 members, 8^3 cells, planned in 4^3 = 64
chunks. The chunked passes never hold more than one chunk's stars.
"""

import numpy as np
import pytest
import unyt
from snapcheck_testing.scale import BOX, LINK_PC, stored_h

CENTRE_KPC = np.array([9.6, 5.0, 5.0])
N_DISC = 30_000


@pytest.fixture(scope="module")
def disc(tmp_path_factory):
    from snapcheck.io.write import write_swift

    rng = np.random.default_rng(5)
    R, phi, z = rng.exponential(0.8, N_DISC), rng.uniform(0, 2 * np.pi, N_DISC), rng.normal(0, 0.1, N_DISC)
    local = np.stack([R * np.cos(phi), R * np.sin(phi), z], axis=1)
    vloc = 200.0 * np.stack([-np.sin(phi), np.cos(phi), np.zeros(N_DISC)], axis=1)  # km/s
    t = np.radians(35.0)
    tilt = np.array([[1, 0, 0], [0, np.cos(t), -np.sin(t)], [0, np.sin(t), np.cos(t)]])
    spos = np.mod(CENTRE_KPC + local @ tilt.T, BOX)
    birth = np.where(rng.uniform(size=N_DISC) < 0.3, -1.0, rng.uniform(1.0, 400.0, N_DISC))
    gpos = rng.uniform(0, BOX, (8000, 3))
    gm = np.full(len(gpos), 1e5)
    h = stored_h(gpos, gm, 0.0, "wendland_c2")
    gas = {"coordinates": unyt.unyt_array(gpos, "kpc"), "masses": unyt.unyt_array(gm, "Msun"),
           "smoothing_lengths": unyt.unyt_array(h, "kpc"), "particle_ids": np.arange(len(gpos)) + 1,
           "densities": unyt.unyt_array(np.ones(len(gpos)), "Msun/kpc**3"),
           "internal_energies": unyt.unyt_array(np.full(len(gpos), 100.0), "km**2/s**2")}
    stars = {"coordinates": unyt.unyt_array(spos, "kpc"), "velocities": unyt.unyt_array(vloc @ tilt.T, "km/s"),
             "masses": unyt.unyt_array(rng.uniform(0.5e5, 1.5e5, N_DISC), "Msun"),
             "particle_ids": np.arange(N_DISC) + 10_000_001, "birth_times": unyt.unyt_array(birth, "Myr")}
    out = tmp_path_factory.mktemp("star_side") / "disc_0000.hdf5"
    write_swift(out, boxsize=BOX * unyt.kpc, time=500 * unyt.Myr, gas=gas, stars=stars, softening=20 * unyt.pc,
                h_min_ratio=0.1, cells=8, nfiles=4)
    return out


@pytest.fixture(scope="module")
def disc_plan(disc):
    from snapcheck.scale import plan_chunks

    return plan_chunks(disc, "1GB", grid=4, linking_length=LINK_PC)


@pytest.fixture(scope="module")
def in_memory(disc):
    import snapcheck
    from snapcheck.stages import find_star_clumps
    from snapcheck.stages.figure_data import star_map

    snap = snapcheck.open(disc)
    clumps = find_star_clumps(snap, linking_length_pc=25.0, min_members=20)
    smap, notes = star_map(snap, snap.stars, clumps.formed, np.asarray(clumps.centre_pc), clumps.table)
    return snap, clumps, smap, notes


def _centre_close(a, b):
    a, b = np.asarray(a, float), np.asarray(b, float)
    return float(np.max(np.abs(a - b)) / np.max(np.abs(b)))


def test_counts_and_centre_equal_in_memory(disc_plan, in_memory):
    from snapcheck.scale.stars import chunked_star_side

    snap, clumps, _, _ = in_memory
    assert len(disc_plan.chunks) == 64
    side = chunked_star_side(snap, disc_plan)
    assert side["n_stars"] == N_DISC == clumps.n_stars
    assert side["n_formed"] == int(clumps.formed.sum()) and 0.6 * N_DISC < side["n_formed"] < 0.8 * N_DISC
    assert _centre_close(side["centre_pc"], clumps.centre_pc) <= 1e-12
    d = np.asarray(side["centre_pc"]) - CENTRE_KPC * 1000
    d -= BOX * 1000 * np.round(d / (BOX * 1000))
    assert np.linalg.norm(d) < 60.0  # the disc's centre, found across the periodic edge
    assert side["note"] == [n for n in clumps.notes if n.startswith("galaxy centre")][0]
    assert side["passes"] > 10  # one pass per shrink step


def test_star_map_is_the_in_memory_image(disc_plan, in_memory):
    from snapcheck.report.panels import MAP_BINS
    from snapcheck.scale.stars import StarSelection, chunked_star_map

    snap, clumps, smap, _ = in_memory
    sel = StarSelection("stars", "birth_times")
    got, notes = chunked_star_map(disc_plan, sel, clumps.centre_pc, clumps.table, velocities=True)
    assert notes == () and got["projection"] == smap["projection"] and smap["projection"].startswith("face-on")
    assert got["radius_pc"] == smap["radius_pc"] == 5000.0
    assert set(got["images"]) == set(smap["images"]) and 25000.0 not in got["images"]
    for R, H in smap["images"].items():
        np.testing.assert_allclose(got["images"][R], H, rtol=1e-12, atol=1e-9)
        # the report's own binning of the in-memory star positions gives the same image
        ref = np.histogram2d(smap["x_pc"], smap["y_pc"], bins=MAP_BINS, range=[[-R, R]] * 2,
                             weights=smap["masses_Msun"])[0]
        np.testing.assert_array_equal(H, ref)
    assert got["r99_pc"] == smap["r99_pc"] and 1000 < got["r99_pc"] < 5000
    assert got["mass_Msun"] == pytest.approx(float(smap["masses_Msun"].sum()), rel=1e-12)
    # face-on: the disc's thin axis is the line of sight, so the mapped stars spread in both x and y
    assert np.std(smap["x_pc"]) > 500 and np.std(smap["y_pc"]) > 500


@pytest.mark.parametrize("ptype", ["stars", "gas"])
def test_subsampled_centre_equals_in_memory(disc_plan, in_memory, monkeypatch, ptype):
    """Above SUBSAMPLE_ABOVE particles both pick the ID-keyed subsample (thresholds lowered to reach it here)."""
    from snapcheck.clumps import centre
    from snapcheck.scale.stars import StarSelection, chunked_centre

    monkeypatch.setattr(centre, "SUBSAMPLE_ABOVE", 5000)
    monkeypatch.setattr(centre, "SUBSAMPLE_SIZE", 2000)
    snap = in_memory[0]
    ps = snap.stars if ptype == "stars" else snap.gas
    sel = StarSelection(ptype, "birth_times" if ptype == "stars" else None)
    pick = np.asarray(ps.birth_times.to_value("Myr")) > 0 if ptype == "stars" else np.ones(len(ps), bool)
    x = ps.coordinates.to_value("pc")[pick]
    m = ps.masses.to_value("Msun")[pick]
    box = np.full(3, BOX * 1000.0)
    ids = np.asarray(ps.particle_ids)[pick]
    ref = centre.shrinking_sphere_centre_pc(x, m, box, centre.SHRINK_FACTOR, centre.MIN_PARTICLES, keys=ids)
    got, passes = chunked_centre(disc_plan, sel, int(pick.sum()), centre.centre_sums(x, m, box))
    assert _centre_close(got, ref) <= 1e-12
    assert 1500 < centre.subsample_mask(ids, int(pick.sum())).sum() < 2500  # about SUBSAMPLE_SIZE


def test_gathered_stars_are_the_snapshot_stars_in_order(disc, disc_plan, in_memory):
    """gather_stars reads every star of the plan's cells once, in the file order (4 members, 64 chunks)."""
    from dataclasses import replace

    import snapcheck
    from snapcheck.scale.gathered import GATHER_BYTES_PER_STAR, can_gather, gather_stars, gathered_rows

    snap = snapcheck.open(disc)
    got = gather_stars(snap, disc_plan)
    ref = in_memory[0].stars
    assert gathered_rows(disc_plan) == len(got) == N_DISC
    np.testing.assert_array_equal(np.asarray(got.particle_ids), np.asarray(ref.particle_ids))
    np.testing.assert_array_equal(got.coordinates.to_value("kpc"), ref.coordinates.to_value("kpc"))
    np.testing.assert_array_equal(got.birth_times.to_value("Myr"), ref.birth_times.to_value("Myr"))
    assert can_gather(disc_plan)
    # the cap: 600 B per star must fit one chunk's budget
    assert not can_gather(replace(disc_plan, chunk_budget=int(N_DISC * GATHER_BYTES_PER_STAR) - 1))
    assert can_gather(replace(disc_plan, chunk_budget=int(N_DISC * GATHER_BYTES_PER_STAR)))


def test_gathered_stage_refuses_to_read_the_gas_for_a_centre(disc, disc_plan):
    """Too few formed stars and no centre given: an error, not a read of the whole gas."""
    import snapcheck
    from snapcheck.errors import InvalidParameterError
    from snapcheck.scale.gathered import gather_stars, gathered_star_stage
    from snapcheck.stages.read import read_info

    snap = snapcheck.open(disc)
    stars = gather_stars(snap, disc_plan)
    few = stars.with_columns({k: getattr(stars, k)[:5] for k in ("coordinates", "masses", "particle_ids",
                                                              "birth_times", "velocities")})
    with pytest.raises(InvalidParameterError, match="centre_pc"):
        gathered_star_stage(snap, read_info(snap), few, link_pc=25.0, min_members=20)
    clumps, _ = gathered_star_stage(snap, read_info(snap), few, link_pc=25.0, min_members=20,
                                    centre_pc=np.array([9600.0, 5000.0, 5000.0]))
    assert clumps.n_stars == 5
