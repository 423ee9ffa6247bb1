"""Properties of snapcheck.clumps.fof: brute-force agreement, invariances, edge cases, errors.

Positions live on a grid of 1/8 in a box of 16 (both powers of two), so translations with
periodic wrapping are exact in floating point, and the linking lengths are chosen so that no
pair distance can equal them: every comparison r < l is unambiguous.
"""

from __future__ import annotations

import sys

import numpy as np
import pytest
import unyt
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays

from snapcheck.clumps import _fof_core as core
from snapcheck.clumps import fof, relabel_groups
from snapcheck.errors import InvalidParameterError, UnitError

F = sys.modules["snapcheck.clumps.fof"]
BOX = 16.0
# squared lengths halfway between multiples of 1/64: never equal to a squared grid distance
LINKS = [float(np.sqrt((m + 0.5) / 64.0)) for m in (3, 20, 60, 150, 400)]

grid_points = st.integers(1, 120).flatmap(
    lambda n: arrays(np.int64, (n, 3), elements=st.integers(0, 127)).map(lambda a: a / 8.0))


def brute_force(x, l, box=None):
    periodic = box is not None
    roots = core.brute_force_labels(np.ascontiguousarray(x, dtype=np.float64),
                                    np.full(3, box if periodic else 0.0), periodic, l * l)
    return relabel_groups(roots)


def partition(labels):
    return {frozenset(np.flatnonzero(labels == g).tolist()) for g in np.unique(labels[labels >= 0])}


@pytest.mark.slow
@settings(max_examples=60, deadline=None)
@given(x=grid_points, l=st.sampled_from(LINKS), periodic=st.booleans(), workers=st.sampled_from([1, 2]))
def test_fof_equals_brute_force_reference(x, l, periodic, workers):
    box = BOX if periodic else None
    assert np.array_equal(fof(x, l, boxsize=box, workers=workers), brute_force(x, l, box))


@pytest.mark.slow
@settings(max_examples=40, deadline=None)
@given(x=grid_points, l=st.sampled_from(LINKS), shift=arrays(np.int64, 3, elements=st.integers(-300, 300)))
def test_fof_is_invariant_under_periodic_translation(x, l, shift):
    moved = np.mod(x + shift / 8.0, BOX)
    assert partition(fof(moved, l, boxsize=BOX)) == partition(fof(x, l, boxsize=BOX))


@pytest.mark.slow
@settings(max_examples=40, deadline=None)
@given(x=grid_points, l=st.sampled_from(LINKS), seed=st.integers(0, 2**32 - 1), periodic=st.booleans())
def test_fof_is_invariant_under_permutation(x, l, seed, periodic):
    box = BOX if periodic else None
    perm = np.random.default_rng(seed).permutation(len(x))
    labels = fof(x, l, boxsize=box)
    permuted = fof(x[perm], l, boxsize=box)
    back = np.empty_like(permuted)
    back[perm] = permuted
    assert partition(back) == partition(labels)
    # group sizes come out in the same order; only ties may be renumbered
    assert np.array_equal(np.bincount(back), np.bincount(labels))


@settings(max_examples=30, deadline=None)
@given(y=st.floats(0, BOX, exclude_max=True), z=st.floats(0, BOX, exclude_max=True),
       gap=st.floats(0.01, 0.99))
@pytest.mark.slow
def test_periodic_images_across_the_box_edge_are_joined(y, z, gap):
    l = 1.0
    x = np.array([[0.5 * gap, y, z], [BOX - 0.5 * gap, y, z]])     # gap apart through the edge
    assert fof(x, l, boxsize=BOX).tolist() == [0, 0]
    assert sorted(fof(x, l).tolist()) == [0, 1]                       # open box: far apart


def _two_clusters(rng, l, gap, n=40):
    """Two clusters of diameter < l; all of A at x <= 0, all of B at x >= gap; closest pair = gap."""
    def half_ball(sign):
        pts = rng.normal(size=(n, 3))
        pts *= (l / 3) * rng.random((n, 1)) ** (1 / 3) / np.linalg.norm(pts, axis=1, keepdims=True)
        pts[:, 0] = -np.abs(pts[:, 0]) * sign
        pts[0] = 0.0
        return pts
    a = half_ball(+1) + 5.0
    b = half_ball(-1) + 5.0
    b[:, 0] += gap
    return np.vstack([a, b])


@pytest.mark.slow
@settings(max_examples=30, deadline=None)
@given(seed=st.integers(0, 2**32 - 1), l=st.floats(0.1, 3.0), periodic=st.booleans())
def test_two_clusters_just_within_the_linking_length_join_and_just_beyond_split(seed, l, periodic):
    rng = np.random.default_rng(seed)
    box = 32.0 if periodic else None
    joined = _two_clusters(rng, l, l * (1 - 1e-9))
    assert np.unique(fof(joined, l, boxsize=box)).tolist() == [0]
    split = _two_clusters(rng, l, l * (1 + 1e-9))
    labels = fof(split, l, boxsize=box)
    assert labels[:40].tolist() == [labels[0]] * 40 and labels[40:].tolist() == [labels[40]] * 40
    assert labels[0] != labels[40]
    # friends only if r < l strictly (SWIFT's rule): at exactly l they stay apart (a dyadic l,
    # so that 5 + l - 5 == l in floating point)
    l_exact = max(0.125, round(l * 8) / 8)
    exact = _two_clusters(rng, l_exact, l_exact)
    assert exact[40, 0] - exact[0, 0] == l_exact
    assert len(np.unique(fof(exact, l_exact, boxsize=box))) == 2


@pytest.mark.slow
def test_thread_slabs_do_not_change_the_groups(monkeypatch):
    """One slab (serial), 16 (the default) or 64 slabs on 1-3 threads give the same groups as brute force."""
    rng = np.random.default_rng(3)
    centres = rng.uniform(0, 100, (60, 3))
    x = np.vstack([rng.uniform(0, 100, (8000, 3))] +
                  [c + rng.normal(0, 0.6, (200, 3)) for c in centres]) % 100.0
    for box in (100.0, None):
        l = 1.05
        reference = brute_force(x, l, box)
        for slabs in (1, 16, 64):
            monkeypatch.setattr(F, "_SLABS", slabs)
            for workers in (1, 2, 3):
                assert np.array_equal(fof(x, l, boxsize=box, workers=workers), reference)
        # with masses: the numbering by mass is the same for any thread count too
        m = rng.uniform(1.0, 2.0, x.shape[0])
        assert np.array_equal(fof(x, l, boxsize=box, masses=m, workers=1), fof(x, l, boxsize=box, masses=m, workers=3))


def _clustered(seed, n_field=3000, n_clumps=20):
    rng = np.random.default_rng(seed)
    centres = rng.uniform(0, 100, (n_clumps, 3))
    return np.vstack([rng.uniform(0, 100, (n_field, 3))] +
                     [c + rng.normal(0, 0.6, (100, 3)) for c in centres]) % 100.0


@pytest.mark.parametrize("box", [None, 100.0])
@pytest.mark.parametrize("pack", [True, False])
def test_the_numpy_sort_of_the_first_call_equals_the_numba_sort(monkeypatch, box, pack):
    """The first call sorts with numpy while numba loads: the same order, positions and cell table."""
    x = _clustered(4)
    if not pack:  # keys too wide for the particle index beside them: numpy's stable argsort
        monkeypatch.setattr(F, "_index_bits", lambda n, dims: 0)
    origin, cell, dims, _ = F._grid(x, 1.05, None if box is None else np.full(3, box))
    numba_sorted = F._sort_cells(x, origin, cell, dims, 2)
    numpy_sorted = F._sort_cells_numpy(x, origin, cell, dims)
    for a, b in zip(numba_sorted, numpy_sorted, strict=True):
        assert a.dtype == b.dtype and np.array_equal(a, b)
    order, spos, keys, start = numba_sorted
    assert np.array_equal(spos, x[order])
    assert np.all(np.diff(keys) > 0) and start[0] == 0 and start[-1] == x.shape[0]
    within = np.diff(order) > 0  # particles of one cell in input order
    assert np.all(within[np.setdiff1d(np.arange(x.shape[0] - 1), start[1:-1] - 1)])


@pytest.mark.parametrize("box", [None, 100.0])
def test_the_first_call_path_gives_the_same_labels_and_kernel_signatures(monkeypatch, box):
    """With the kernels loaded in a second thread (a process's first call) the labels are the same.

    Each kernel of the FoF path ends up compiled for one signature only: the loader's calls on no
    particles have the types of the real calls, so nothing is typed (or compiled) twice.
    """
    x = _clustered(5)
    m = np.random.default_rng(6).uniform(1.0, 2.0, x.shape[0])
    warm = [fof(x, 1.05, boxsize=box, workers=2), fof(x, 1.05, boxsize=box, masses=m, min_members=3, workers=2)]
    monkeypatch.setattr(F, "_kernels_loaded", lambda: False)
    first = [fof(x, 1.05, boxsize=box, workers=2), fof(x, 1.05, boxsize=box, masses=m, min_members=3, workers=2)]
    for a, b in zip(warm, first, strict=True):
        assert np.array_equal(a, b)
    assert np.array_equal(warm[0], brute_force(x, 1.05, box))
    for kernel in (core.cell_keys, core.gather_cells, core.link_slabs, core.link_boundaries,
                   core.label_particles):
        assert len(kernel.signatures) == 1, kernel.__name__


def test_groups_are_numbered_by_mass_when_masses_are_given():
    x = np.array([[0, 0, 0], [0.5, 0, 0], [0.9, 0, 0], [10, 0, 0], [10.5, 0, 0]], float)
    assert fof(x, 0.6).tolist() == [0, 0, 0, 1, 1]
    m = np.array([1, 1, 1, 5, 5.0])
    assert fof(x, 0.6, masses=m).tolist() == [1, 1, 1, 0, 0]
    assert fof(x, 0.6, masses=m, min_members=3).tolist() == [0, 0, 0, -1, -1]


def test_ties_are_numbered_by_lowest_particle_index():
    x = np.array([[10, 0, 0], [0, 0, 0], [10.5, 0, 0], [0.5, 0, 0]], float)
    assert fof(x, 0.6).tolist() == [0, 1, 0, 1]


def test_unyt_positions_and_linking_length_in_different_units():
    x = unyt.unyt_array([[0, 0, 0], [0.02, 0, 0], [0.1, 0, 0]], "kpc")
    assert fof(x, 25 * unyt.pc).tolist() == [0, 0, 1]
    assert fof(x, 25 * unyt.pc, boxsize=0.11 * unyt.kpc).tolist() == [0, 0, 0]


def test_mean_separation_fraction_uses_box_volume_over_count():
    x = np.array([[0, 0, 0], [0.19, 0, 0], [5, 5, 5], [5.21, 5, 5]], float)
    # (V / N)^(1/3) = (1000 / 4)^(1/3) = 6.2996: l = 0.19025 (links 0.19, not 0.21), then l = 0.2142
    assert fof(x, boxsize=10.0, mean_separation_fraction=0.0302).tolist() == [0, 0, 1, 2]
    assert fof(x, boxsize=10.0, mean_separation_fraction=0.034).tolist() == [0, 0, 1, 1]


def test_positions_outside_the_box_are_wrapped():
    x = np.array([[-0.1, 1, 1], [10.05, 1, 1], [5, 5, 5]])
    assert fof(x, 0.2, boxsize=10.0).tolist() == [0, 0, 1]


def test_positions_in_the_internal_unit_are_read_in_place_and_left_unchanged():
    """pc positions are not copied (the internal unit); wrapping into the box still copies them."""
    x = unyt.unyt_array([[-0.1, 1, 1], [10.05, 1, 1], [5, 5, 5]], "pc")
    before = x.d.copy()
    assert np.shares_memory(F._coerce_positions(x, "positions", True), x.d)
    assert fof(x, 0.2 * unyt.pc, boxsize=10 * unyt.pc).tolist() == [0, 0, 1]
    assert fof(x.to("kpc"), 0.2 * unyt.pc, boxsize=10 * unyt.pc).tolist() == [0, 0, 1]
    assert np.array_equal(x.d, before)


def test_empty_and_single_particle_sets():
    assert fof(np.zeros((0, 3)), 1.0).tolist() == []
    assert fof(np.zeros((1, 3)), 1.0).tolist() == [0]
    assert fof(np.zeros((1, 3)), 1.0, min_members=2).tolist() == [-1]


@pytest.mark.parametrize("call, error, match", [
    (lambda: fof(np.zeros((3, 2)), 1.0), InvalidParameterError, r"shape \(N, 3\)"),
    (lambda: fof(np.array([[0, 0, np.nan]]), 1.0), InvalidParameterError, "NaN"),
    (lambda: fof(np.zeros((2, 3)), -1.0), InvalidParameterError, "positive"),
    (lambda: fof(np.zeros((2, 3)), 1.0, min_members=0), InvalidParameterError, "min_members"),
    (lambda: fof(unyt.unyt_array(np.zeros((2, 3)), "pc"), 1.0), UnitError, "unit of length"),
    (lambda: fof(np.zeros((2, 3)), 1 * unyt.pc), UnitError, "plain floats"),
    (lambda: fof(unyt.unyt_array(np.zeros((2, 3)), "pc"), 1 * unyt.Msun), UnitError, "not a length"),
    (lambda: fof(np.zeros((2, 3)), mean_separation_fraction=0.2), InvalidParameterError, "needs boxsize"),
    (lambda: fof(np.zeros((2, 3)), 1.0, mean_separation_fraction=0.2), InvalidParameterError, "exactly one"),
    (lambda: fof(np.zeros((2, 3)), 1.0, boxsize=[1.0, 2.0]), InvalidParameterError, "one per axis"),
    (lambda: fof(np.zeros((2, 3)), 1.0, masses=[1.0]), InvalidParameterError, "one per position"),
    (lambda: fof(np.zeros((2, 3)), 1.0, workers=0), InvalidParameterError, "workers"),
    (lambda: fof(np.array([[0, 0, 0], [1e30, 0, 0]]), 1e-12), InvalidParameterError, "too small"),
])
def test_bad_input_gives_one_clear_error(call, error, match):
    with pytest.raises(error, match=match):
        call()


def test_gadget4_search_radius_doubles_until_four_linking_lengths():
    from snapcheck.clumps import gadget4_search_radius

    # 0.1 l -> 0.2 -> ... -> 3.2 l (< 4 l, so once more) -> 6.4 l
    assert gadget4_search_radius(0.1, 1.0) == pytest.approx(6.4)
    radii = gadget4_search_radius(np.array([0.5, 3.9, 4.0, 9.0]), 1.0)
    np.testing.assert_allclose(radii, [4.0, 7.8, 4.0, 9.0])
    q = gadget4_search_radius(unyt.unyt_array([10.0], "pc"), 25 * unyt.pc)
    assert q.units == unyt.pc and float(q[0]) == pytest.approx(160.0)


def test_attach_to_nearest_takes_the_nearest_primary_within_the_radius():
    from snapcheck.clumps import attach_to_nearest

    primary = np.array([[0.0, 0, 0], [1.0, 0, 0], [9.8, 0, 0]])
    labels = np.array([4, 7, 9])
    secondary = np.array([[0.4, 0, 0], [0.6, 0, 0], [5.0, 0, 0], [0.1, 0, 0]])
    assert attach_to_nearest(primary, labels, secondary, 0.5).tolist() == [4, 7, -1, 4]
    # periodic: 0.1 is 0.3 from 9.8 through the edge, but 0.1 from 0.0
    assert attach_to_nearest(primary[[1, 2]], labels[[1, 2]], secondary[[3]], 0.5, boxsize=10.0).tolist() == [9]
    # strictly closer than the radius
    assert attach_to_nearest(primary, labels, np.array([[0.0, 3.0, 4.0]]), 5.0).tolist() == [-1]
    assert attach_to_nearest(primary, labels, np.array([[0.0, 3.0, 4.0]]), 5.0 + 1e-9).tolist() == [4]
