"""The h-rho solve converges from any starting h, reports what does not, and ignores bad guesses.

Regression for issue 16: started from h = 300 pc everywhere, six isolated particles near dense
clumps of the 1e6-particle benchmark galaxy stayed at the 100-step limit (plain Newton in ln H
jumped between the two sides of the root) and were flagged ``converged=False`` with no warning.
"""

import numpy as np
import pytest
import unyt
from hypothesis import HealthCheck, example, given, settings
from hypothesis import strategies as st

from snapcheck.sph import DensityConvergenceWarning, _solve, density

FIELDS = ("densities", "kernel_support", "neighbour_counts")


def _clumpy(rng, n_bg, clumps, side):
    """A uniform background in a cube of ``side`` pc plus Plummer clumps (n, scale radius in pc)."""
    parts = [rng.uniform(0.0, side, (n_bg, 3))]
    for n, a in clumps:
        u = rng.uniform(0.0, 1.0, n) * (1.0 - 1e-9)
        r = np.minimum(a / np.sqrt(u ** (-2.0 / 3.0) - 1.0), 10.0 * a)
        v = rng.normal(size=(n, 3))
        v /= np.linalg.norm(v, axis=1)[:, None]
        parts.append(rng.uniform(0.2 * side, 0.8 * side, 3) + v * r[:, None])
    return np.concatenate(parts) % side


def _isolated_near_a_clump():
    """A sparse medium (one particle per ~150 pc) and a clump of 1500 particles within ~20 pc.

    Started at H = 580 pc, the sparse particles' Newton step in ln H lands at ~40 pc (only the
    particle itself inside) and from there back at ~520 pc (the clump inside): the oscillation of
    the six rows of issue 16.
    """
    rng = np.random.default_rng(3)
    bg = rng.uniform(0.0, 1500.0, (1000, 3))
    clump = 750.0 + rng.normal(scale=6.0, size=(1500, 3))
    return np.concatenate([bg, clump])


def test_isolated_particles_converge_from_a_support_many_times_too_large(monkeypatch):
    monkeypatch.setattr(_solve, "GUESS_TRUST", np.inf)   # use every guess as given
    pos = _isolated_near_a_clump() * unyt.pc
    kw = dict(boxsize=1500 * unyt.pc, tolerance=1e-8)
    ref = density(pos, 1e3 * unyt.Msun, **kw)
    bad = density(pos, 1e3 * unyt.Msun, h_guess=np.full(len(pos), 300.0) * unyt.pc, **kw)
    assert ref.converged.all() and bad.converged.all() and bad.n_not_converged == 0
    np.testing.assert_allclose(bad.densities.d, ref.densities.d, rtol=1e-6)
    # the safeguard keeps the step count logarithmic: 300 pc -> ~1 pc to 1e-8 in well under 100 steps
    assert bad.iterations.max() <= 40


@settings(max_examples=15, deadline=None, suppress_health_check=[HealthCheck.too_slow,
                                                                 HealthCheck.function_scoped_fixture])
@given(
    seed=st.integers(0, 2**31 - 1),
    n_bg=st.integers(20, 150),
    clumps=st.lists(st.tuples(st.integers(30, 250), st.floats(0.5, 20.0)), min_size=1, max_size=3),
    periodic=st.booleans(),
    definition=st.sampled_from(["swift", "gadget"]),
    trust_all=st.booleans(),
    spread=st.floats(0.0, 3.0),
)
# found by this test: in a 300 pc periodic box, a group's leaf lying across the half-box from the
# group centre was skipped by its box in the wrong image, and particle 66 missed 3 of its 84
# neighbours (H 0.036 % too large, rho 0.19 % too low); _solve._ball_from_leaves now tests such
# leaves in the image nearest the particle
@example(seed=487, n_bg=128, clumps=[(76, 5.0)], periodic=True, definition="swift", trust_all=False, spread=0.0)
def test_any_starting_h_gives_the_brute_force_result(monkeypatch, seed, n_bg, clumps, periodic, definition,
                                                     trust_all, spread):
    """Random starting h (log-uniform over +-spread dex around 10 pc) on clumpy sets."""
    if trust_all:
        monkeypatch.setattr(_solve, "GUESS_TRUST", np.inf)
    else:
        monkeypatch.setattr(_solve, "GUESS_TRUST", 2.0)
    rng = np.random.default_rng(seed)
    side = 300.0
    pos = _clumpy(rng, n_bg, clumps, side)
    n = len(pos)
    mass = rng.uniform(0.5, 2.0, n)
    h0 = 10.0 ** (1.0 + rng.uniform(-spread, spread, n))
    kw = dict(definition=definition, tolerance=1e-10, n_ngb=32, boxsize=side * unyt.pc if periodic else None)
    fast = density(pos * unyt.pc, mass * unyt.Msun, h_guess=h0 * unyt.pc, **kw)
    ref = density(pos * unyt.pc, mass * unyt.Msun, backend="reference", **kw)
    assert fast.n_not_converged == ref.n_not_converged    # only particles without a root (a box too small)
    for flag in ("converged", "at_h_min", "at_h_max"):
        np.testing.assert_array_equal(getattr(fast, flag), getattr(ref, flag), err_msg=flag)
    for name in FIELDS:
        np.testing.assert_allclose(np.asarray(getattr(fast, name)), np.asarray(getattr(ref, name)), rtol=1e-7,
                                   err_msg=name)


def test_a_particle_at_the_step_limit_is_reported_with_a_warning(monkeypatch):
    monkeypatch.setattr(_solve, "MAX_ITERATIONS", 2)
    monkeypatch.setattr(_solve, "GUESS_TRUST", np.inf)
    pos = _isolated_near_a_clump() * unyt.pc
    with pytest.warns(DensityConvergenceWarning, match=r"particle\(s\) did not converge"):
        d = density(pos, 1e3 * unyt.Msun, boxsize=1500 * unyt.pc, tolerance=1e-8,
                    h_guess=np.full(len(pos), 300.0) * unyt.pc)
    assert d.n_not_converged > 0
    assert d.n_not_converged == int((~d.converged).sum())
    assert (d.iterations[~d.converged] == 2).all()


def test_particles_without_a_root_are_counted_but_not_warned_about():
    # more exact duplicates than N_ngb: no support satisfies the definition (documented, no warning)
    rng = np.random.default_rng(1)
    pos = np.concatenate([np.full((80, 3), 50.0), rng.uniform(0.0, 100.0, (300, 3))])
    d = density(pos * unyt.pc, 1.0 * unyt.Msun, boxsize=100 * unyt.pc)
    assert d.n_not_converged == 80


@pytest.mark.parametrize("factor", [30.0, 1.0 / 30.0])
def test_a_guess_far_from_the_tree_estimate_is_ignored(factor):
    """The cost does not follow a bad start: such a guess takes the from-scratch path exactly."""
    rng = np.random.default_rng(7)
    pos = _clumpy(rng, 2000, [(800, 5.0), (500, 15.0)], 1000.0) * unyt.pc
    kw = dict(boxsize=1000 * unyt.pc)
    scratch = density(pos, 1.0 * unyt.Msun, **kw)
    far = density(pos, 1.0 * unyt.Msun, h_guess=scratch.smoothing_lengths * factor, **kw)
    np.testing.assert_array_equal(far.densities.d, scratch.densities.d)
    np.testing.assert_array_equal(far.iterations, scratch.iterations)


def test_a_good_guess_is_used_and_saves_steps():
    rng = np.random.default_rng(8)
    pos = _clumpy(rng, 2000, [(800, 5.0), (500, 15.0)], 1000.0) * unyt.pc
    kw = dict(boxsize=1000 * unyt.pc)
    scratch = density(pos, 1.0 * unyt.Msun, **kw)
    good = density(pos, 1.0 * unyt.Msun, h_guess=scratch.smoothing_lengths, **kw)
    np.testing.assert_allclose(good.densities.d, scratch.densities.d, rtol=1e-3)
    assert good.iterations.mean() < scratch.iterations.mean()
