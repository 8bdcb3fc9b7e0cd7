"""Shared array helpers, against numpy's own (slower) implementations."""
from __future__ import annotations

import itertools

import numpy as np
import pytest

from bbweights._arrays import unique_rows


@pytest.mark.parametrize("high", [1, 6, 2**20, 2**40])
@pytest.mark.parametrize("cols", [1, 2, 3])
def test_unique_rows_is_numpys_unique_along_rows(high, cols):
    # Small ranges give many duplicates; 2**40 in 2 or 3 columns overflows one int64 and takes numpy's path.
    rng = np.random.default_rng(high + cols)
    for low, rows in ((0, 200), (-7, 150), (0, 0), (3, 1)):
        A = rng.integers(low, low + high, (rows, cols))
        for flags in itertools.product([False, True], repeat=3):
            expected = np.unique(A, axis=0, return_index=flags[0], return_inverse=flags[1], return_counts=flags[2])
            got = unique_rows(A, *flags)
            if not any(flags):
                np.testing.assert_array_equal(got, expected)
                continue
            assert len(got) == len(expected) == 1 + sum(flags)
            for g, e in zip(got, expected):
                np.testing.assert_array_equal(g, e if e.ndim == 2 and g.ndim == 2 else np.ravel(e))
            if flags[1]:
                np.testing.assert_array_equal(got[0][got[1 + flags[0]]], A)  # the inverse rebuilds A


def test_unique_rows_of_floats_are_numpys():
    A = np.array([[0.5, 1.0], [0.25, 2.0], [0.5, 1.0]])
    rows, counts = unique_rows(A, return_counts=True)
    np.testing.assert_array_equal(rows, [[0.25, 2.0], [0.5, 1.0]])
    np.testing.assert_array_equal(counts, [1, 2])


def test_concatenated_ranges_are_the_aranges_joined():
    from bbweights._arrays import concatenated_ranges

    rng = np.random.default_rng(5)
    starts, counts = rng.integers(-50, 50, 40), rng.integers(0, 6, 40)
    expected = np.concatenate([np.arange(s, s + c) for s, c in zip(starts, counts)])
    np.testing.assert_array_equal(concatenated_ranges(starts, counts), expected)
    np.testing.assert_array_equal(concatenated_ranges(0, counts),
                                  np.concatenate([np.arange(c) for c in counts]))  # local counters
    assert concatenated_ranges([], []).size == 0


def test_run_starts_are_the_first_places_of_equal_runs():
    from bbweights._arrays import run_starts

    rng = np.random.default_rng(8)
    a = np.sort(rng.integers(0, 15, 60))
    starts = run_starts(a)
    expected = [k for k in range(len(a)) if k == 0 or a[k] != a[k - 1]]
    np.testing.assert_array_equal(starts, expected)
    np.testing.assert_array_equal(a[starts], np.unique(a))
    assert run_starts(np.zeros(0)).dtype == np.int64 and run_starts(np.zeros(0)).size == 0


def test_runs_number_each_entry_by_its_run_of_equal_values():
    from bbweights._arrays import run_starts, runs

    rng = np.random.default_rng(9)
    a = np.sort(rng.integers(0, 12, 50))
    starts, labels = runs(a)
    np.testing.assert_array_equal(starts, run_starts(a))
    expected = np.searchsorted(np.unique(a), a)  # sorted: the k-th distinct value is the k-th run
    np.testing.assert_array_equal(labels, expected)
    np.testing.assert_array_equal(starts[labels], [np.flatnonzero(a == v)[0] for v in a])
    # Unsorted input: runs of equal neighbours, not distinct values.
    s, lab = runs([2, 2, 1, 2])
    assert s.tolist() == [0, 2, 3] and lab.tolist() == [0, 0, 1, 2]
    s, lab = runs(np.zeros(0))
    assert s.dtype == lab.dtype == np.int64 and s.size == lab.size == 0
