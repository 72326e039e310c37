"""What a log can identify of each module's reward table (pure numpy/scipy).

The reward decomposition of :mod:`modfit.checks.decompose` fits
``G_t ~ sum_{i active} r_i(s_i, a_i)``: a linear model whose design ``A`` has
one row per step and one column per visited reward entry ``(module, state,
action)``, with a 1 for each active module's entry. An entry is *identified*
iff its unit vector lies in the row space of ``A`` - equivalently, iff every
null-space direction of ``A`` is zero on it. This module finds the rank and the
null space of ``A`` without ever forming a dense matrix of the whole design:

1. *peeling*: a column that appears in a single remaining row is solved by that
   row from the others; the row and the column are removed and, in reverse
   order, the column's null-space coordinates are the negative sum of the other
   entries' (this removes the many entries a log visits only once);
2. the remaining *core* is split into connected components of its co-occurrence
   graph (entries linked when they are ever active in the same step); the null
   space of each component is that of its small dense normal matrix
   (:func:`scipy.linalg.eigh`); columns the peeling emptied are free (unit
   null-space directions).

References
----------
Rothkopf & Ballard (2013), section 5.1: two modules that are always active
together can never be told apart (the rank condition).
"""

from __future__ import annotations

from collections import deque
from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np
import scipy.linalg
import scipy.sparse as sp
from scipy.sparse.csgraph import connected_components

from modfit.agent.spec import ReplayData

#: Largest (entries x null directions) block of one component held densely.
MAX_DENSE_BLOCK = 60_000_000


@dataclass
class Design:
    """The least-squares design of a reward decomposition.

    Attributes
    ----------
    matrix : scipy.sparse.csr_matrix [T, n]
        One row per step, one column per visited entry; a 1 for each active
        module's entry.
    entries : int64 [n, 3]
        ``(module, state, action)`` of each column, sorted.
    reward : float64 [T]
        The global reward ``G_t`` of each step.
    active : bool [T, M]
        Active modules of each step.
    truth_sum, truth_sumsq : float64 [n]
        Sum and sum of squares of the module's own (true) reward over the
        visits of each entry where it is known.
    truth_count : int64 [n]
        Visits of each entry with a known own reward.
    """

    matrix: sp.csr_matrix
    entries: np.ndarray
    reward: np.ndarray
    active: np.ndarray
    truth_sum: np.ndarray
    truth_sumsq: np.ndarray
    truth_count: np.ndarray

    @property
    def n_steps(self) -> int:
        return int(self.matrix.shape[0])

    @property
    def n_entries(self) -> int:
        return int(self.matrix.shape[1])

    @property
    def visits(self) -> np.ndarray:
        """int64 [n]: steps in which each entry is active."""
        return np.diff(self.matrix.tocsc().indptr).astype(np.int64)


def build_design(data: ReplayData | Sequence[ReplayData], n_states: int, n_actions: int) -> Design:
    """The sparse design of ``G_t ~ sum_{i active} r_i(s_i, a_i)``.

    Parameters
    ----------
    data : ReplayData or sequence of ReplayData
        One or several subjects' steps (pooled: their rows are stacked).
    n_states, n_actions : int
        The largest state and action counts (for flat entry indices).

    Returns
    -------
    Design
    """
    parts = [data] if isinstance(data, ReplayData) else list(data)
    if not parts:
        raise ValueError("build_design: no steps given")
    active = np.concatenate([d.active for d in parts], axis=0)
    states = np.concatenate([d.states for d in parts], axis=0)
    actions = np.concatenate([d.actions for d in parts], axis=0)
    reward = np.concatenate([d.reward for d in parts]).astype(np.float64)
    own = np.concatenate([d.module_rewards for d in parts], axis=0)
    T = active.shape[0]
    tt, ii = np.nonzero(active)
    flat = (ii * n_states + states[tt, ii]) * n_actions + actions[tt, ii]
    uniq, cols = np.unique(flat, return_inverse=True)
    matrix = sp.csr_matrix((np.ones(tt.size), (tt, cols)), shape=(T, uniq.size), dtype=np.float64)
    entries = np.stack(
        [uniq // (n_states * n_actions), (uniq // n_actions) % n_states, uniq % n_actions], axis=1
    ).astype(np.int64)
    r = own[tt, ii]
    known = np.isfinite(r)
    n = uniq.size
    truth_sum = np.bincount(cols[known], weights=r[known], minlength=n)
    truth_sumsq = np.bincount(cols[known], weights=r[known] ** 2, minlength=n)
    truth_count = np.bincount(cols[known], minlength=n).astype(np.int64)
    return Design(matrix, entries, reward, active, truth_sum, truth_sumsq, truth_count)


@dataclass
class Identifiability:
    """What the design of a reward decomposition identifies.

    Attributes
    ----------
    rank : int
        Rank of the design matrix.
    n_entries : int
        Visited entries (columns).
    identified : bool [n]
        Entries whose value the log determines (unit vector in the row space).
    coactive_groups : list of int64 arrays
        Groups (size >= 2) of entries that are always active in the same steps:
        only their sum is identified.
    inseparable_modules : list of (int, int)
        Pairs of modules that are active in exactly the same steps: their
        rewards cannot be separated, only their sum.
    n_components : int
        Connected components of the entries' co-occurrence graph.
    n_peeled : int
        Entries solved by peeling (visited in a single remaining row).
    largest_core : int
        Entries in the largest core component given to the dense solver.
    projected : float64 [n] or None
        The vector passed as ``project`` with its null-space component removed
        (the minimum-norm vector with the same fit).
    """

    rank: int
    n_entries: int
    identified: np.ndarray
    coactive_groups: list = field(default_factory=list)
    inseparable_modules: list = field(default_factory=list)
    n_components: int = 0
    n_peeled: int = 0
    largest_core: int = 0
    projected: np.ndarray | None = None

    @property
    def null_dim(self) -> int:
        """Dimension of the null space: ``n_entries - rank``."""
        return self.n_entries - self.rank


def inseparable_modules(active: np.ndarray) -> list[tuple[int, int]]:
    """Pairs of modules active in exactly the same steps (each active at least once).

    Parameters
    ----------
    active : bool [T, M]

    Returns
    -------
    list of (i, j) with i < j
    """
    active = np.asarray(active, dtype=bool)
    groups: dict[bytes, list[int]] = {}
    for i in range(active.shape[1]):
        col = active[:, i]
        if col.any():
            groups.setdefault(np.packbits(col).tobytes(), []).append(i)
    pairs = []
    for members in groups.values():
        for a in range(len(members)):
            for b in range(a + 1, len(members)):
                pairs.append((members[a], members[b]))
    return sorted(pairs)


def coactive_groups(matrix: sp.spmatrix) -> list[np.ndarray]:
    """Groups of columns (size >= 2) with identical row sets."""
    csc = sp.csc_matrix(matrix)
    groups: dict[bytes, list[int]] = {}
    for j in range(csc.shape[1]):
        rows = csc.indices[csc.indptr[j] : csc.indptr[j + 1]]
        groups.setdefault(np.sort(rows).tobytes(), []).append(j)
    return [np.array(g, dtype=np.int64) for g in groups.values() if len(g) > 1]


def _peel(csr: sp.csr_matrix, csc: sp.csc_matrix):
    """Remove columns seen in one remaining row, with that row, until none is left."""
    T, n = csr.shape
    count = np.diff(csc.indptr).astype(np.int64)
    row_alive = np.ones(T, dtype=bool)
    peeled = np.zeros(n, dtype=bool)
    order: list[tuple[int, int]] = []
    queue = deque(np.flatnonzero(count == 1).tolist())
    indptr_c, indices_c = csc.indptr, csc.indices
    indptr_r, indices_r = csr.indptr, csr.indices
    while queue:
        j = queue.popleft()
        if peeled[j] or count[j] != 1:
            continue
        rows = indices_c[indptr_c[j] : indptr_c[j + 1]]
        r = int(rows[row_alive[rows]][0])
        row_alive[r] = False
        peeled[j] = True
        order.append((j, r))
        for f in indices_r[indptr_r[r] : indptr_r[r + 1]]:
            count[f] -= 1
            if count[f] == 1 and not peeled[f]:
                queue.append(int(f))
    return order, peeled, row_alive, count


def _split(normal: sp.csr_matrix, cols: np.ndarray) -> list[np.ndarray]:
    """``cols`` split into the connected components of ``normal`` restricted to them."""
    n_comp, label = connected_components(normal[cols][:, cols], directed=False)
    if n_comp == 1:
        return [cols]
    order = np.argsort(label, kind="stable")
    bounds = np.searchsorted(label[order], np.arange(n_comp + 1))
    return [cols[order[a:b]] for a, b in zip(bounds[:-1], bounds[1:], strict=True)]


def _dense_null_space(normal: sp.csr_matrix, cols: np.ndarray) -> np.ndarray:
    """Orthonormal null space of the normal matrix restricted to ``cols`` ([len(cols), k])."""
    sub = normal[cols][:, cols].toarray()
    if cols.size == 1:
        return np.zeros((1, 0)) if sub[0, 0] > 0 else np.ones((1, 1))
    bound = float(np.abs(sub).sum(axis=1).max())  # Gershgorin bound of the largest eigenvalue
    tol = max(bound, 1.0) * cols.size * np.finfo(float).eps * 100
    w, v = scipy.linalg.eigh(sub, driver="evr", subset_by_value=(-np.inf, tol))
    return v[:, w <= tol]


def analyse_design(
    matrix: sp.spmatrix, active: np.ndarray | None = None, project: np.ndarray | None = None
) -> Identifiability:
    """Rank, null space and identified entries of a decomposition's design.

    Parameters
    ----------
    matrix : sparse [T, n]
        The design (one row per step, a 1 for each active entry).
    active : bool [T, M], optional
        Active modules per step, for the module-level report.
    project : float64 [n], optional
        A vector to project onto the row space (returned as ``projected``):
        e.g. a least-squares solution, made the minimum-norm one.

    Returns
    -------
    Identifiability
    """
    csr = sp.csr_matrix(matrix, dtype=np.float64)
    csr.sum_duplicates()
    csc = csr.tocsc()
    T, n = csr.shape
    identified = np.zeros(n, dtype=bool)
    if n == 0:
        return Identifiability(0, 0, identified)

    order, peeled, row_alive, count = _peel(csr, csc)
    free = ~peeled & (count == 0)
    core = ~peeled & (count > 0)

    # components of the full co-occurrence graph (a row's entries are linked)
    normal = (csc.T @ csc).tocsr()
    n_comp, label = connected_components(normal, directed=False)
    core_rows = csr[row_alive]
    core_normal = (core_rows.T @ core_rows).tocsr()

    members: list[list[int]] = [[] for _ in range(n_comp)]
    for j in range(n):
        members[label[j]].append(j)
    peel_by_comp: list[list[tuple[int, int]]] = [[] for _ in range(n_comp)]
    for j, r in order:
        peel_by_comp[label[j]].append((j, r))

    null_dim = 0
    largest_core = 0
    projected = None if project is None else np.array(project, dtype=np.float64)
    for c in range(n_comp):
        cols = np.array(members[c], dtype=np.int64)
        local = {int(j): k for k, j in enumerate(cols)}
        ccore = cols[core[cols]]
        cfree = cols[free[cols]]
        blocks = []
        if ccore.size:
            for sub_cols in _split(core_normal, ccore):
                largest_core = max(largest_core, int(sub_cols.size))
                blocks.append((sub_cols, _dense_null_space(core_normal, sub_cols)))
        k_core = sum(b[1].shape[1] for b in blocks)
        k = k_core + cfree.size
        null_dim += k
        if k == 0:
            identified[cols] = True
            continue
        if cols.size * k > MAX_DENSE_BLOCK:
            raise MemoryError(
                f"identifiability: a component of {cols.size} entries has {k} null-space "
                f"directions; more than the {MAX_DENSE_BLOCK} numbers held at once"
            )
        N = np.zeros((cols.size, k))
        at = 0
        for sub_cols, basis in blocks:
            N[np.ix_([local[int(j)] for j in sub_cols], range(at, at + basis.shape[1]))] = basis
            at += basis.shape[1]
        for m, j in enumerate(cfree):
            N[local[int(j)], k_core + m] = 1.0
        for j, r in reversed(peel_by_comp[c]):
            others = [local[int(f)] for f in csr.indices[csr.indptr[r] : csr.indptr[r + 1]]]
            others.remove(local[int(j)])
            if others:
                N[local[int(j)]] = -N[others].sum(axis=0)
        scale = np.abs(N).max()
        identified[cols] = np.abs(N).max(axis=1) <= 1e-8 * max(scale, 1.0)
        if projected is not None:
            # least-squares fit of x by the null directions, on the rows they touch
            rows_u = np.flatnonzero(~identified[cols])
            Nu = N[rows_u]
            coef = scipy.linalg.lstsq(Nu, projected[cols[rows_u]], lapack_driver="gelsy")[0]
            projected[cols[rows_u]] -= Nu @ coef

    return Identifiability(
        rank=n - null_dim,
        n_entries=n,
        identified=identified,
        coactive_groups=coactive_groups(csc),
        inseparable_modules=[] if active is None else inseparable_modules(active),
        n_components=int(n_comp),
        n_peeled=len(order),
        largest_core=largest_core,
        projected=projected,
    )
