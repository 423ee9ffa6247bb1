"""Rows.select: the selected rows in read order, read in runs (sparse selections read about their own rows)."""

import numpy as np
from hypothesis import given
from hypothesis import strategies as st

from snapcheck.io.rows import Rows


@st.composite
def rows_and_mask(draw):
    segments = []
    for f in range(draw(st.integers(1, 3))):
        start = draw(st.integers(0, 50))
        stop = start + draw(st.integers(1, 300))
        if draw(st.booleans()):
            segments.append((f, start, stop))
        else:
            picks = sorted(draw(st.sets(st.integers(start, stop - 1), min_size=1, max_size=40)))
            segments.append((f, picks))
    rows = Rows()
    for seg in segments:
        rows = rows + (Rows.from_ranges([seg]) if len(seg) == 3 else Rows.from_picks(seg[0], seg[1]))
    mask = np.array(draw(st.lists(st.booleans(), min_size=len(rows), max_size=len(rows))), dtype=bool)
    return rows, mask, draw(st.integers(0, 64))


@given(rows_and_mask())
def test_select_keeps_the_masked_rows_in_order(case):
    rows, mask, gap = case
    got = rows.select(mask, gap=gap)
    assert np.array_equal(got.file_rows(), rows.file_rows()[mask])
    assert len(got) == int(mask.sum())
    for _, a, b, picks in got.segments:  # a span read whole holds no gap of more than `gap` rows
        kept = np.arange(a, b) if picks is None else picks
        assert kept[0] == a and kept[-1] == b - 1
        assert kept.size < 2 or np.diff(kept).max() <= gap + 1 or picks is None


def test_a_sparse_selection_reads_its_runs_not_the_span_around_them():
    rows = Rows.from_ranges([(0, 0, 1_000_000)])
    mask = np.zeros(1_000_000, bool)
    mask[[10, 11, 12, 500_000, 999_999]] = True
    got = rows.select(mask)
    assert sum(b - a for _, a, b, _ in got.segments) == 5
