"""The solved h does not depend on the tree a particle was solved in (the chunked audit's premise).

A chunk solves its own particles in a tree of its own + ghost particles, with other tree groups
and so other starting points and bisection brackets than the whole snapshot's solve. At the
audit's tolerance (1e-10) every solve ends at the float64 root: a Newton step that meets the
tolerance lands within ~tol^2 of it, and a solve that ended with a bisection step takes one
Newton step more. Without that step 1 % of the particles ended up to 1e-10 apart, and a float32
per-particle file of a chunked audit differed from the in-memory one.
"""

import numpy as np
import unyt
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from snapcheck.sph import density
from snapcheck.units import DEFAULT_DENSITY_TOLERANCE

SIDE = 1000.0  # pc, periodic box


def _clumpy(seed, n_bg, n_clump, scale):
    rng = np.random.default_rng(seed)
    clump = rng.uniform(300.0, 700.0, 3) + rng.normal(scale=scale, size=(n_clump, 3))
    return np.concatenate([rng.uniform(0.0, SIDE, (n_bg, 3)), clump]) % SIDE


@settings(max_examples=12, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(seed=st.integers(0, 2**31 - 1), n_bg=st.integers(2500, 5000), n_clump=st.integers(0, 800),
       scale=st.floats(2.0, 60.0), cut=st.floats(0.25, 0.45))
def test_a_slab_solved_in_its_own_tree_gives_the_whole_box_h(seed, n_bg, n_clump, scale, cut):
    pos = _clumpy(seed, n_bg, n_clump, scale)
    mass = np.full(len(pos), 1e4) * unyt.Msun
    kw = dict(boxsize=SIDE * unyt.pc, tolerance=DEFAULT_DENSITY_TOLERANCE)
    whole = density(pos * unyt.pc, mass, **kw)
    H = whole.kernel_support.to_value("pc")
    # a slab of particles and every particle within its largest support: their own tree
    x = pos[:, 0]
    lo, hi = 0.1 * SIDE, cut * SIDE
    own = (x >= lo) & (x < hi)
    width = H[own].max() * 1.01
    after_lo, before_lo = (x - lo) % SIDE, (lo - x) % SIDE  # periodic distances along x
    rows = np.flatnonzero((after_lo < hi - lo + width) | (before_lo < width))
    assert rows.size < len(pos)  # a tree of its own, not the whole box again
    targets = own[rows]
    part = density(pos[rows] * unyt.pc, mass[rows], particles=targets, **kw)
    got = part.kernel_support.to_value("pc")[targets]
    want = H[rows][targets]
    assert part.converged[targets].all() and whole.converged.all()
    np.testing.assert_allclose(got, want, rtol=1e-13, atol=0)
    np.testing.assert_allclose(part.densities.to_value("Msun/pc**3")[targets],
                               whole.densities.to_value("Msun/pc**3")[rows][targets], rtol=1e-12, atol=0)
