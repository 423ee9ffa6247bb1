"""The numba kd-tree backend against the brute-force reference, and the density API's contracts."""

import numpy as np
import pytest
import unyt
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from snapcheck.errors import InvalidParameterError, UnitError
from snapcheck.sph import KERNELS, density, kernel_density

FIELDS = ("densities", "kernel_support", "neighbour_counts")
FLAGS = ("converged", "at_h_min", "at_h_max")


def _compare(a, b, rtol):
    for flag in FLAGS:
        np.testing.assert_array_equal(getattr(a, flag), getattr(b, flag), err_msg=flag)
    for name in FIELDS:
        np.testing.assert_allclose(np.asarray(getattr(a, name)), np.asarray(getattr(b, name)), rtol=rtol,
                                   err_msg=name)


@settings(max_examples=25, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(
    seed=st.integers(0, 2**31 - 1),
    n=st.integers(60, 220),
    periodic=st.booleans(),
    clumped=st.booleans(),
    unequal=st.booleans(),
    kernel=st.sampled_from(sorted(KERNELS)),
    definition=st.sampled_from(["swift", "gadget"]),
    h_min_pc=st.sampled_from([0.0, 3.0, 8.0]),
)
@pytest.mark.slow
def test_numba_backend_matches_brute_force_reference(seed, n, periodic, clumped, unequal, kernel, definition,
                                                     h_min_pc):
    rng = np.random.default_rng(seed)
    pos = rng.uniform(0.0, 100.0, (n, 3))
    if clumped:  # a dense knot: densities over orders of magnitude
        k = n // 3
        pos[:k] = 50.0 + rng.normal(scale=2.0, size=(k, 3))
    mass = rng.uniform(0.5, 2.0, n) if unequal else np.ones(n)
    kw = dict(kernel=kernel, definition=definition, h_min=h_min_pc * unyt.pc, tolerance=1e-10,
              boxsize=100 * unyt.pc if periodic else None, n_ngb=32 if n < 120 else None)
    fast = density(pos * unyt.pc, mass * unyt.Msun, **kw)
    ref = density(pos * unyt.pc, mass * unyt.Msun, backend="reference", **kw)
    _compare(fast, ref, rtol=1e-7)


def test_duplicate_positions_count_with_full_weight():
    rng = np.random.default_rng(5)
    pos = rng.uniform(0, 100, (300, 3))
    pos[1] = pos[0]
    pos[2] = pos[0]
    kw = dict(boxsize=100 * unyt.pc, tolerance=1e-10)
    fast = density(pos * unyt.pc, 1.0 * unyt.Msun, **kw)
    _compare(fast, density(pos * unyt.pc, 1.0 * unyt.Msun, backend="reference", **kw), rtol=1e-7)
    assert fast.densities[0] == fast.densities[1] == fast.densities[2]
    assert fast.converged.all()


def test_more_duplicates_than_neighbours_is_flagged_not_converged():
    rng = np.random.default_rng(6)
    pos = np.vstack([np.full((80, 3), 30.0), rng.uniform(0, 100, (200, 3))])
    d = density(pos * unyt.pc, 1.0 * unyt.Msun, boxsize=100 * unyt.pc)
    assert not d.converged[:80].any() and d.converged[80:].all()
    assert np.isfinite(d.densities[:80]).all()
    # with h_min the clump is simply clamped
    d2 = density(pos * unyt.pc, 1.0 * unyt.Msun, boxsize=100 * unyt.pc, h_min=2 * unyt.pc)
    assert d2.converged.all() and d2.at_h_min[:80].all()


def test_box_too_small_for_the_neighbour_number_is_flagged():
    rng = np.random.default_rng(7)
    d = density(rng.uniform(0, 10, (30, 3)) * unyt.pc, 1 * unyt.Msun, boxsize=10 * unyt.pc)
    assert not d.converged.any()
    np.testing.assert_allclose(d.kernel_support.to_value("pc"), 5.0, rtol=1e-9)   # half the box


def test_open_box_with_too_few_particles_is_flagged():
    # N_ngb = 57.27 needs sum_j f(r_ij / H) = 4.09 (Wendland C2): 4 particles reach it at large H, 3 never
    rng = np.random.default_rng(8)
    assert not density(rng.uniform(0, 10, (3, 3)) * unyt.pc, 1 * unyt.Msun).converged.any()
    assert density(rng.uniform(0, 10, (5, 3)) * unyt.pc, 1 * unyt.Msun).converged.all()


def test_h_max_clamps_the_smoothing_length():
    rng = np.random.default_rng(9)
    pos = rng.uniform(0, 100, (400, 3))
    free = density(pos * unyt.pc, 1 * unyt.Msun, boxsize=100 * unyt.pc)
    h_max = np.median(free.smoothing_lengths)
    d = density(pos * unyt.pc, 1 * unyt.Msun, boxsize=100 * unyt.pc, h_max=h_max)
    above = free.smoothing_lengths > h_max
    assert d.at_h_max[above].all() and not d.at_h_max[~above].any()
    np.testing.assert_allclose(d.smoothing_lengths[above].to_value("pc"), float(h_max.to("pc")), rtol=1e-12)
    assert d.converged.all()
    _compare(d, density(pos * unyt.pc, 1 * unyt.Msun, boxsize=100 * unyt.pc, h_max=h_max, backend="reference"),
             rtol=2e-4)


def test_h_min_clamps_and_keeps_the_kernel_sum():
    rng = np.random.default_rng(10)
    pos = np.vstack([rng.normal(50, 1.0, (100, 3)), rng.uniform(0, 100, (300, 3))])
    d = density(pos * unyt.pc, 1 * unyt.Msun, boxsize=100 * unyt.pc, h_min=4 * unyt.pc)
    assert d.at_h_min[:100].sum() > 80
    assert (d.smoothing_lengths >= 4 * unyt.pc * (1 - 1e-12)).all()
    rho = kernel_density(pos * unyt.pc, 1 * unyt.Msun, d.smoothing_lengths, boxsize=100 * unyt.pc)
    np.testing.assert_allclose(np.asarray(rho), np.asarray(d.densities), rtol=1e-12)


def test_workers_one_and_two_give_identical_results():
    rng = np.random.default_rng(11)
    pos = np.vstack([rng.normal(30, 2.0, (3000, 3)), rng.uniform(0, 100, (5000, 3))]) % 100
    a = density(pos * unyt.pc, 1 * unyt.Msun, boxsize=100 * unyt.pc, workers=1)
    b = density(pos * unyt.pc, 1 * unyt.Msun, boxsize=100 * unyt.pc, workers=2)
    for name in FIELDS + FLAGS + ("iterations",):
        np.testing.assert_array_equal(np.asarray(getattr(a, name)), np.asarray(getattr(b, name)), err_msg=name)


def test_particle_subset_matches_the_full_solve():
    rng = np.random.default_rng(12)
    pos = rng.uniform(0, 100, (2000, 3))
    full = density(pos * unyt.pc, 1 * unyt.Msun, boxsize=100 * unyt.pc, tolerance=1e-10)
    sel = rng.choice(2000, 50, replace=False)
    part = density(pos * unyt.pc, 1 * unyt.Msun, boxsize=100 * unyt.pc, tolerance=1e-10, particles=sel)
    np.testing.assert_allclose(part.densities[sel], full.densities[sel], rtol=1e-9)
    assert part.recomputed.sum() == 50 and np.isnan(part.densities[~part.recomputed]).all()


def test_periodic_wrap_folds_coordinates_into_the_box():
    rng = np.random.default_rng(13)
    pos = rng.uniform(0, 100, (500, 3))
    shifted = pos.copy()
    shifted[:10] -= 100.0                     # outside, one box below
    shifted[10, 0] = -1e-18                   # x % L would give exactly L
    pos[10, 0] = 0.0
    a = density(pos * unyt.pc, 1 * unyt.Msun, boxsize=100 * unyt.pc)
    b = density(shifted * unyt.pc, 1 * unyt.Msun, boxsize=100 * unyt.pc)
    np.testing.assert_allclose(np.asarray(a.densities), np.asarray(b.densities), rtol=1e-9)


def test_result_units_and_nH():
    rng = np.random.default_rng(14)
    d = density(rng.uniform(0, 1, (300, 3)) * unyt.kpc, 1e5 * unyt.Msun, boxsize=1 * unyt.kpc,
                hydrogen_mass_fraction=0.752)
    assert d.densities.units == unyt.Unit("Msun/pc**3") and d.smoothing_lengths.units == unyt.Unit("pc")
    expected = d.densities.to("g/cm**3") * 0.752 / unyt.physical_constants.mass_hydrogen
    np.testing.assert_allclose(d.nH.to_value("cm**-3"), expected.to_value("cm**-3"), rtol=1e-6)
    assert d.h_min == 0 * unyt.pc and d.kernel == "wendland_c2" and d.definition == "swift"
    np.testing.assert_allclose(d.kernel_support.d, 1.936492 * d.smoothing_lengths.d)


@pytest.mark.parametrize(("kwargs", "error", "needle"), [
    (dict(positions=np.zeros((5, 3))), UnitError, "positions"),
    (dict(positions=np.zeros((5, 2)) * unyt.pc), InvalidParameterError, "shape (N, 3)"),
    (dict(positions=np.array([[0, 0, np.nan]] * 5) * unyt.pc), InvalidParameterError, "NaN"),
    (dict(masses=-1 * unyt.Msun), InvalidParameterError, "masses"),
    (dict(masses=np.ones(4) * unyt.Msun), InvalidParameterError, "shape (5,)"),
    (dict(masses=np.ones(5)), UnitError, "masses"),
    (dict(h_min=-1 * unyt.pc), InvalidParameterError, "h_min"),
    (dict(h_min=5 * unyt.Msun), UnitError, "h_min"),
    (dict(h_min=2 * unyt.pc, h_max=1 * unyt.pc), InvalidParameterError, "h_max"),
    (dict(boxsize=-1 * unyt.pc), InvalidParameterError, "boxsize"),
    (dict(boxsize=10.0), UnitError, "boxsize"),
    (dict(kernel="gaussian"), InvalidParameterError, "kernel"),
    (dict(definition="gizmo"), InvalidParameterError, "definition"),
    (dict(backend="gpu"), InvalidParameterError, "backend"),
    (dict(tolerance=0.5), InvalidParameterError, "tolerance"),
    (dict(workers=0), InvalidParameterError, "workers"),
    (dict(eta=-1.0), InvalidParameterError, "eta"),
    (dict(particles=[7]), InvalidParameterError, "particles"),
])
def test_bad_input_raises_one_clear_error(kwargs, error, needle):
    args = dict(positions=np.random.default_rng(0).uniform(0, 1, (5, 3)) * unyt.pc, masses=1 * unyt.Msun)
    args.update(kwargs)
    with pytest.raises(error) as info:
        density(args.pop("positions"), args.pop("masses"), **args)
    assert needle in str(info.value)


def test_progress_bar_gives_the_same_result(capsys):
    rng = np.random.default_rng(15)
    pos = rng.uniform(0, 100, (3000, 3)) * unyt.pc
    a = density(pos, 1 * unyt.Msun, boxsize=100 * unyt.pc)
    b = density(pos, 1 * unyt.Msun, boxsize=100 * unyt.pc, progress=True)
    np.testing.assert_array_equal(np.asarray(a.densities), np.asarray(b.densities))
    assert "SPH density" in capsys.readouterr().err
