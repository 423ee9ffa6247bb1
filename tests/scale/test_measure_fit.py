"""The bytes-per-particle measurement tells a chunk's fixed part (the cell table's) from its part per particle.

Issue 29, eighth pass: on the 1e8-gas benchmark (512,000 top-level cells) the one-cell sample of
86,496 particles measured 283.8 B per particle read, a sample of 428,499 particles 206.0 B: about
8.4 MB of each peak are temporaries over every cell, which the one-sample ratio spread over the
sample's few particles, so that the plan cut 100 chunks of one tile where 64 of up to two fit
(the serial audit 281 s -> 218 s, within the limit). ``measure.per_particle`` fits both parts from
two samples; ``measure.fit_sample`` picks the second where the table's part matters.
"""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from snapcheck_testing.scale import ShippingEngine

import snapcheck.scale.measure as measure
from snapcheck.scale.measure import fit_sample, measurer, per_particle, sample_chunks


@settings(max_examples=200, deadline=None)
@given(p=st.floats(50, 600), fixed=st.floats(1e5, 5e7), n=st.integers(10_000, 500_000),
       growth=st.floats(2.0, 8.0), budget=st.floats(1e8, 4e9))
def test_the_fit_recovers_both_parts(p, fixed, n, growth, budget):
    n_big = int(growth * n)
    got = per_particle(fixed + p * n, n, fixed + p * n_big, n_big, budget)
    alone = (fixed + p * n) / n
    # p (1 + F / budget), unless the sample alone says less (a sample larger than a chunk of the budget)
    assert got == pytest.approx(min(alone, p * (1 + fixed / budget)), rel=1e-6)  # a difference of two peaks: rounding
    assert got <= alone * (1 + 1e-12)  # never above the sample's own ratio
    # a chunk whose estimate fills the budget holds its fixed part too, within fixed^2 / budget (for a sample
    # smaller than such a chunk, as the plan's samples are: at most a third of the budget at the bound)
    if p * n > budget:
        return
    n_chunk = budget / got
    assert fixed + p * n_chunk <= budget * (1 + 1e-6) + fixed ** 2 / budget


def test_noise_gives_the_samples_own_ratio():
    assert per_particle(2.0e7, 100_000, 9.0e7, 400_000, 1e9) == 200.0  # the larger costs more per particle: F < 0
    assert per_particle(2.0e7, 100_000, 1.0e7, 400_000, 1e9) == 200.0  # a smaller peak: p < 0
    assert per_particle(2.0e7, 100_000, 3.0e7, 100_000, 1e9) == 200.0  # no larger sample


def test_a_small_table_needs_no_second_sample(swift_plan):
    _, chunk = sample_chunks(swift_plan)
    assert fit_sample(swift_plan, chunk) is None  # 512 cells: their part is negligible


def test_the_second_sample_grows_the_first(swift_plan, monkeypatch):
    monkeypatch.setattr(measure, "TABLE_BYTES_PER_CELL", 1e9)  # as if the table were huge
    _, chunk = sample_chunks(swift_plan)
    larger = fit_sample(swift_plan, chunk)
    assert larger is not None
    assert np.isin(chunk.cells, larger.cells).all()
    assert larger.counts["gas"] >= 2 * chunk.counts["gas"]
    assert larger.counts["gas"] * measure.BYTES_PER_PARTICLE_BOUND <= swift_plan.chunk_budget / 2


def test_the_dask_measurement_ships_the_second_sample(swift_plan, monkeypatch):
    monkeypatch.setattr(measure, "TABLE_BYTES_PER_CELL", 1e9)
    value = measurer(ShippingEngine())(swift_plan)  # the spec must hold both samples (else SpecTooNarrow)
    serial = measure.measure_bytes_per_particle(swift_plan, measure.sample_solve)
    assert 20 < value < 2000 and 20 < serial < 2000
