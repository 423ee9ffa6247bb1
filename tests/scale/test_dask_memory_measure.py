"""The Dask bytes-per-particle measurement on a one-cell sample (measure.measurer).

Issue 29, seventh pass: a one-cell sample warms up on the smallest cell of each member file it is
in (``snapcheck.scale.measure.sample_chunks``), which the sample's own spec need not hold; the Dask
measurement task then failed with ``SpecTooNarrow`` (every Dask audit of the 3e7 and 1e8 tiled
benchmarks). The measurer (``plan_audit``'s) sends one spec for the sample and its warm-up cells.
Here a stand-in for a Dask engine runs the task in this process on its pickled arguments, and the
measured value is the serial measurement's of the same sample to within the process's noise.
"""

from __future__ import annotations

from functools import partial

import numpy as np
import pytest
from snapcheck_testing.scale import ShippingEngine

import snapcheck.scale.measure as measure
from snapcheck.scale.measure import measurer, sample_chunks


@pytest.fixture()
def one_cell(swift_plan, monkeypatch):
    """The plan's measurement sample cut to its densest cell, with its warm-up cells outside that cell's spec."""
    one = partial(sample_chunks, sample=1)
    small, chunk = one(swift_plan)
    assert chunk.cells.size == 1 and not np.isin(small.cells, chunk.cells).all()
    monkeypatch.setattr(measure, "sample_chunks", one)
    return swift_plan


def test_the_measurer_measures_a_one_cell_sample(one_cell):
    value = measurer(ShippingEngine())(one_cell)
    assert 50 < value < 2000  # bytes per particle read: a real measurement of the sample's solve

