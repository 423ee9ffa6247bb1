"""Density ghosts kept particle by particle, and a Dask spec's ghost layer's held positions (issue 29's reads).

* :func:`snapcheck.scale.ghosts.near_owned_particles` keeps exactly the candidates within an owned
  particle's own width (brute force, open and periodic boxes, balls across the faces);
* a chunk then keeps only the ghosts inside some owned particle's stored support x the ghost
  margin, not every ghost within its cell's widest: fewer ghosts and fewer masses read, the
  in-memory densities (a particle whose solved support outgrows its own width is solved again);
* on specs (Dask), each chunk's spec carries the held positions of its ghost layer's rows too, so its
  ghost candidates' positions are not read from the files; where that would cost a chunk, only its
  own rows' (tested on the plan of ``swift_multi``: 8 SWIFT members, 8^3 cells, 2e5 gas, sub-cells).
"""

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from snapcheck_testing.scale import LINK_PC, TIGHT, by_id

import snapcheck
import snapcheck.scale.density as density_mod
from snapcheck.io.rows import READS, reset_read_stats
from snapcheck.scale import chunked_density, plan_chunks
from snapcheck.scale.ghosts import near_owned_particles

BPP = 300.0
BUDGET = int(20_000 * BPP)


def _brute(xo, w, x, box):
    d = x[:, None, :] - xo[None, :, :]
    if box is not None:
        d -= box * np.round(d / box)
    return ((d * d).sum(-1) < w[None, :] ** 2).any(1)


@settings(max_examples=60, deadline=None)
@given(seed=st.integers(0, 2**31), periodic=st.booleans(), n_owned=st.integers(1, 200), n=st.integers(0, 300),
       reach=st.floats(0.01, 0.45))
def test_near_owned_particles_is_the_brute_force_test(seed, periodic, n_owned, n, reach):
    rng = np.random.default_rng(seed)
    box = rng.uniform(5.0, 50.0, 3) if periodic else None
    side = box if periodic else np.full(3, 10.0)
    xo, x = rng.uniform(0, side, (n_owned, 3)), rng.uniform(0, side, (n, 3))
    w = rng.uniform(0, reach, n_owned) * float(np.min(side)) * rng.lognormal(0, 1, n_owned).clip(0, 1)
    assert np.array_equal(near_owned_particles(xo, w, x, box), _brute(xo, w, x, box))


def test_balls_across_every_face_reach_the_other_side():
    box = np.array([10.0, 10.0, 10.0])
    xo = np.array([[0.1, 0.1, 0.1], [9.9, 5.0, 5.0]])
    x = np.array([[9.95, 9.95, 9.95], [0.05, 5.0, 5.0], [5.0, 5.0, 5.0], [9.5, 9.5, 9.5]])
    np.testing.assert_array_equal(near_owned_particles(xo, np.array([0.5, 0.3]), x, box), [True, True, False, False])


def _gas_reads(dataset: str) -> int:
    return sum(v for (_, d), v in READS.read.items() if d == f"/PartType0/{dataset}")


def _densities(plan, monkeypatch, per_particle: bool):
    monkeypatch.setattr(density_mod, "PARTICLE_GHOSTS", per_particle)
    reset_read_stats()
    parts = chunked_density(plan, tolerance=TIGHT)
    return parts, _gas_reads("Masses")


def test_per_particle_ghosts_read_fewer_masses_for_the_in_memory_densities(swift_multi, swift_reference, monkeypatch):
    plan = plan_chunks(snapcheck.open(swift_multi), BUDGET, bytes_per_particle=BPP, linking_length=LINK_PC)
    cells, m_cells = _densities(plan, monkeypatch, False)
    own, m_own = _densities(plan, monkeypatch, True)
    assert sum(p.n_read for p in own) < 0.9 * sum(p.n_read for p in cells)  # fewer ghosts
    assert m_own < m_cells
    ref_ids, ref_rho = by_id(swift_reference["ids"], swift_reference["tight"].densities.to_value("Msun/pc**3"))
    for parts in (own, cells):
        ids, rho = by_id(np.concatenate([p.particle_ids for p in parts]), np.concatenate([p.densities for p in parts]))
        assert np.array_equal(ids, ref_ids)
        np.testing.assert_allclose(rho, ref_rho, rtol=1e-12)
    # the sparse region's stored h are 5 % short of the solved ones, within the 10 % margin: no particle solved again
    assert sum(p.redone for p in own) == 0


def test_a_particle_outgrowing_its_own_width_is_solved_again(swift_multi, swift_reference, monkeypatch):
    """With no margin over the stored supports, the sparse region's particles (stored h 5 % short) need wider layers."""
    plan = plan_chunks(snapcheck.open(swift_multi), BUDGET, bytes_per_particle=BPP, linking_length=LINK_PC,
                       ghost_margin=1.0)
    parts, _ = _densities(plan, monkeypatch, True)
    assert sum(p.redone for p in parts) > 0
    ids, rho = by_id(np.concatenate([p.particle_ids for p in parts]), np.concatenate([p.densities for p in parts]))
    ref_ids, ref_rho = by_id(swift_reference["ids"], swift_reference["tight"].densities.to_value("Msun/pc**3"))
    assert np.array_equal(ids, ref_ids)
    np.testing.assert_allclose(rho, ref_rho, rtol=1e-12)


@pytest.fixture(scope="module")
def spec_plans(swift_multi):
    import snapcheck.scale.plan as plan_mod

    with pytest.MonkeyPatch.context() as mp:
        mp.setattr(plan_mod, "HELD_FRACTION", 0.9)
        held = plan_chunks(swift_multi, 8 * BUDGET, bytes_per_particle=BPP, linking_length=LINK_PC, specs=True)
        mp.setattr(plan_mod, "HELD_FRACTION", 0.0)
        plain = plan_chunks(swift_multi, 8 * BUDGET, bytes_per_particle=BPP, linking_length=LINK_PC, specs=True)
    return held, plain


def test_specs_carry_their_ghost_layers_held_positions(spec_plans):
    from snapcheck.scale.specs import chunk_spec

    held, _ = spec_plans
    assert held.held_bytes > held.h_held_bytes and held.ghost_positions_held
    tc = held.table.types["gas"]
    beyond = 0
    for c in held.chunks:
        own = {tuple(r) for r in tc.rows(np.asarray(c.cells, np.int64)).file_rows()}
        for rows, values in chunk_spec(held, c).held["gas"]:
            if "coordinates" in values:
                assert values["coordinates"].shape == (len(rows), 3)
                beyond += sum(tuple(r) not in own for r in rows.file_rows())
    assert beyond > 0  # held positions of rows beyond the chunks' own: their ghost layers'


def test_chunks_on_specs_read_no_held_ghost_position_again(spec_plans, monkeypatch):
    from snapcheck.scale.engines import SerialEngine

    held, plain = spec_plans
    reset_read_stats()
    a = chunked_density(plain, SerialEngine(specs=True), workers=1)
    x_plain = _gas_reads("Coordinates")
    reset_read_stats()
    b = chunked_density(held, SerialEngine(specs=True), workers=1)
    x_held = _gas_reads("Coordinates")
    monkeypatch.setattr(held, "ghost_positions_held", False)
    reset_read_stats()
    c = chunked_density(held, SerialEngine(specs=True), workers=1)
    x_own = _gas_reads("Coordinates")
    assert x_held < x_own < x_plain
    for p, q, r in zip(a, b, c, strict=True):
        assert np.array_equal(p.particle_ids, q.particle_ids) and np.array_equal(p.densities, q.densities)
        assert np.array_equal(p.densities, r.densities)
