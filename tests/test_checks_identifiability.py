"""Identifiability of reward entries: peeling + component null spaces against dense algebra."""

import numpy as np
import scipy.linalg
import scipy.sparse as sp

from modfit.checks.identifiability import analyse_design, inseparable_modules


def dense_reference(A):
    Z = scipy.linalg.null_space(A)
    ident = np.abs(Z).max(axis=1) < 1e-8 if Z.size else np.ones(A.shape[1], bool)
    return np.linalg.matrix_rank(A), ident, Z


def test_matches_dense_null_space_on_random_designs():
    rng = np.random.default_rng(0)
    for _ in range(150):
        T, n = rng.integers(1, 30), rng.integers(1, 25)
        A = (rng.random((T, n)) < rng.uniform(0.05, 0.4)).astype(float)
        A = A[:, A.sum(axis=0) > 0]
        if A.shape[1] == 0:
            continue
        x = rng.normal(size=A.shape[1])
        idf = analyse_design(sp.csr_matrix(A), project=x)
        rank, ident, Z = dense_reference(A)
        assert idf.rank == rank
        np.testing.assert_array_equal(idf.identified, ident)
        # the projection removes exactly the null-space component
        expected = x - Z @ (Z.T @ x) if Z.size else x
        np.testing.assert_allclose(idf.projected, expected, atol=1e-8)


def test_peeled_entry_of_an_inseparable_pair_is_identified():
    # x, y always together; z seen once with them: z = G - (x + y) is identified
    A = np.array([[1, 1, 0], [1, 1, 0], [1, 1, 1]], dtype=float)
    idf = analyse_design(sp.csr_matrix(A))
    np.testing.assert_array_equal(idf.identified, [False, False, True])
    assert idf.rank == 2
    assert [g.tolist() for g in idf.coactive_groups] == [[0, 1]]


def test_inseparable_module_pairs():
    active = np.array([[1, 1, 0, 0], [1, 1, 1, 0], [0, 0, 1, 0]], dtype=bool)
    assert inseparable_modules(active) == [(0, 1)]  # module 3 never active: not listed
