"""Linked-cell neighbour search equals the O(N^2) reference."""

from __future__ import annotations

import numpy as np
import pytest

from fem_dem.dem.neighbors import brute_force_pairs, build_pairs, transfer_history


def cloud(n, dim, poly, seed):
    rng = np.random.default_rng(seed)
    x = np.zeros((n, 3))
    x[:, :dim] = rng.random((n, dim)) * (0.2 if dim == 3 else 0.5)
    r = rng.uniform(0.002, 0.008, n) if poly else np.full(n, 0.005)
    return x, r


@pytest.mark.parametrize("dim", [2, 3])
@pytest.mark.parametrize("poly", [False, True], ids=["mono", "poly"])
def test_linked_cells_equal_brute_force_across_rebuilds(dim, poly):
    x, r = cloud(800, dim, poly, seed=dim + 10 * poly)
    rng = np.random.default_rng(7)
    skin = 0.002
    for _ in range(4):  # move, rebuild, compare
        a = build_pairs(x, r, skin, dim)
        b = brute_force_pairs(x, r, skin)
        assert len(a[0]) > 100
        np.testing.assert_array_equal(a[2], b[2])
        np.testing.assert_array_equal(a[0], b[0])
        np.testing.assert_array_equal(a[1], b[1])
        x[:, :dim] += rng.normal(scale=0.003, size=(len(r), dim))


def test_sparse_cloud_and_history_transfer():
    x, r = cloud(50, 3, True, seed=3)
    x *= 100.0  # very sparse: the cell grid is coarsened, the answer is the same
    a = build_pairs(x, r, 0.5, 3)
    b = brute_force_pairs(x, r, 0.5)
    np.testing.assert_array_equal(a[2], b[2])
    old_keys = np.array([3, 7, 11], dtype=np.int64)
    old = np.array([[1.0, 2.0, 3.0], [4.0, 5.0, 6.0], [7.0, 8.0, 9.0]])
    new = transfer_history(old_keys, old, np.array([1, 7, 11, 12], dtype=np.int64))
    np.testing.assert_array_equal(new, [[0, 0, 0], [4, 5, 6], [7, 8, 9], [0, 0, 0]])
