"""Least-squares decomposition of the global reward into module reward tables (cvxpy).

Every step of a log says ``G_t = sum_{i active} r_i(s_i, a_i)`` (MODEL.md eq.
11). :func:`decompose` solves the least-squares problem

    minimise  sum_t (G_t - sum_{i active at t} r_i(s_i,t, a_t))^2
    over the visited entries r_i(s, a)   [optionally lo <= r <= hi, r >= 0]

with cvxpy (Clarabel by default) to a certified optimum, and reports which
entries the log identifies (:mod:`modfit.checks.identifiability`), how far the
solution is from the truth (the ``reward_<module>`` columns of a simulated
log) and from an agent's online credit-assignment estimates, which
:func:`online_estimates` recomputes along the log with the agent's own compiled
kernel.
"""

from __future__ import annotations

import time
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field

import numpy as np
import pandas as pd
import scipy.sparse as sp

from modfit.agent.agent import kalman_size, table_shape
from modfit.agent.config import AgentConfig
from modfit.agent.spec import ModuleSpec, ReplayData
from modfit.checks.identifiability import Identifiability, analyse_design, build_design
from modfit.checks.status import check_status
from modfit.errors import UserError
from modfit.kernels import agent as kernels

#: Tolerance of "the true reward of an entry varies across its visits".
TRUTH_VARIES_TOL = 1e-9


@dataclass
class Decomposition:
    """The least-squares reward decomposition of a log and what it identifies.

    Attributes
    ----------
    tables : dict of str -> float64 [S_i, A_i]
        Each module's decomposed reward table; NaN for never-visited entries.
        Unidentified entries hold one of the optimal values (the minimum-norm
        one when no bounds are given), not a determined reward.
    identified : dict of str -> bool [S_i, A_i]
        True where the log determines the entry (False for never-visited ones).
    n_visits : dict of str -> int64 [S_i, A_i]
        Steps in which each entry is active.
    truth_tables : dict of str -> float64 [S_i, A_i] or None
        Mean of the module's own (true) reward over the visits of each entry,
        where the log carries it.
    rank : int
        Rank of the design (identified linear combinations of entries).
    n_entries : int
        Visited entries (the variables of the problem).
    n_steps : int
        Steps (rows) used.
    residual_rms : float
        RMS of ``G - fitted`` over the steps.
    status : str
        cvxpy's status (``optimal``, or ``optimal_inaccurate`` with a warning).
    solve_time : float
        Seconds of the cvxpy solve (the identifiability analysis excluded).
    analysis_time : float
        Seconds of the identifiability analysis.
    inseparable_modules : list of (str, str)
        Modules active in exactly the same steps: only their sum is identified.
    coactive_groups : list of list of (str, int, int)
        Groups of entries always active in the same steps (only their sum is
        identified).
    distance_to_truth : float or None
        RMS over identified entries with a known truth of ``estimate - truth``.
    n_truth_varies : int
        Entries whose true reward differs between visits (stochastic rewards);
        their truth is a mean, so an exact match is not expected.
    distance_to_rhat : float or None
        RMS over identified entries of ``estimate - rhat`` for the given online
        estimates.
    subjects : list of str
        Subjects pooled.
    module_names : list of str
    identifiability : Identifiability
        The full analysis (rank, components, peeled entries, ...).
    notes : list of str
    """

    tables: dict
    identified: dict
    n_visits: dict
    truth_tables: dict | None
    rank: int
    n_entries: int
    n_steps: int
    residual_rms: float
    status: str
    solve_time: float
    analysis_time: float
    inseparable_modules: list
    coactive_groups: list
    distance_to_truth: float | None
    n_truth_varies: int
    distance_to_rhat: float | None
    subjects: list
    module_names: list
    identifiability: Identifiability
    bounds: tuple[float, float] | None = None
    nonneg: bool = False
    rhat_tables: dict | None = None
    notes: list = field(default_factory=list)

    def summary(self) -> str:
        """A readable report: rank, identified entries per module, separability, distances."""
        idf = self.identifiability
        subj = self.subjects[0] if len(self.subjects) == 1 else f"{len(self.subjects)} pooled"
        constraint = []
        if self.nonneg:
            constraint.append("r >= 0")
        if self.bounds is not None:
            constraint.append(f"{self.bounds[0]:g} <= r <= {self.bounds[1]:g}")
        lines = [
            f"Reward decomposition: {self.n_steps} steps, subjects: {subj}",
            "  least squares G ~ sum of active modules' r(s, a)"
            + (f", subject to {' and '.join(constraint)}" if constraint else ""),
            f"  solver status {self.status} in {self.solve_time:.2f} s "
            f"(identifiability analysis {self.analysis_time:.2f} s)",
            f"  visited entries {self.n_entries}, rank {self.rank}, "
            f"null-space dimension {idf.null_dim}",
            f"  identified entries {int(sum(v.sum() for v in self.identified.values()))} "
            f"of {self.n_entries}",
            f"  residual RMS {self.residual_rms:.4g}",
        ]
        if self.distance_to_truth is not None:
            extra = (
                f" ({self.n_truth_varies} entries with a true reward that varies across "
                "visits: their truth is a mean)"
                if self.n_truth_varies
                else ""
            )
            lines.append(
                f"  distance to truth (RMS, identified entries) {self.distance_to_truth:.4g}{extra}"
            )
        if self.distance_to_rhat is not None:
            lines.append(
                f"  distance to the online estimates (RMS, identified entries) "
                f"{self.distance_to_rhat:.4g}"
            )
        lines.append("")
        width = max(len(n) for n in self.module_names)
        lines.append(f"  {'module':<{width}}  visited  identified  unidentified  never visited")
        for name in self.module_names:
            visited = int((self.n_visits[name] > 0).sum())
            ident = int(self.identified[name].sum())
            never = int(self.n_visits[name].size - visited)
            lines.append(
                f"  {name:<{width}}  {visited:>7}  {ident:>10}  {visited - ident:>12}  {never:>13}"
            )
        if self.inseparable_modules:
            lines.append("")
            for a, b in self.inseparable_modules:
                lines.append(
                    f"  modules {a} and {b} are always active together: their rewards "
                    "cannot be separated, only their sum"
                )
        if self.coactive_groups:
            lines.append(
                f"  {len(self.coactive_groups)} groups of entries are only ever active "
                "together (only each group's sum is identified)"
            )
        for note in self.notes:
            lines.append(f"  note: {note}")
        return "\n".join(lines)

    def distance_to(self, rhat) -> float | None:
        """RMS over identified entries of ``estimate - rhat`` (no new solve).

        Parameters
        ----------
        rhat : dict of str -> array [S, A], or list of arrays in module order
            Other estimates of the reward tables (e.g. :func:`online_estimates`).
        """
        modules = [ModuleSpec(n, t.shape[0], t.shape[1]) for n, t in self.tables.items()]
        tables = _rhat_tables(rhat, modules)
        diffs = [(self.tables[n] - tables[n])[self.identified[n]] for n in self.module_names]
        return _rms(np.concatenate(diffs))

    def to_frame(self) -> pd.DataFrame:
        """One row per visited entry.

        Columns: ``module, state, action, estimate, identified, n_visits,
        truth`` (NaN when unknown) and ``rhat`` when online estimates were given.
        """
        rows = []
        for name in self.module_names:
            visits = self.n_visits[name]
            s, a = np.nonzero(visits > 0)
            frame = {
                "module": np.full(s.size, name, dtype=object),
                "state": s.astype(np.int64),
                "action": a.astype(np.int64),
                "estimate": self.tables[name][s, a],
                "identified": self.identified[name][s, a],
                "n_visits": visits[s, a].astype(np.int64),
                "truth": (
                    self.truth_tables[name][s, a]
                    if self.truth_tables is not None
                    else np.full(s.size, np.nan)
                ),
            }
            if self.rhat_tables is not None:
                frame["rhat"] = self.rhat_tables[name][s, a]
            rows.append(pd.DataFrame(frame))
        return pd.concat(rows, ignore_index=True)


# ---------------------------------------------------------------------- inputs
def _subjects(log, subject: str | None) -> list[str]:
    if subject is None:
        subjects = list(log.subjects)
        if not subjects:
            raise UserError(f"{log.path}: the log has no steps")
        return subjects
    log.replay_data(subject)  # raises a UserError naming the log's subjects
    return [str(subject)]


def _replay(log, subject: str) -> ReplayData:
    """The subject's arrays; true rewards from ``info_true_reward_<m>`` when no ``reward_<m>``."""
    data = log.replay_data(subject)
    names = log.module_names
    cols = [f"info_true_reward_{n}" for n in names]
    if np.isnan(data.module_rewards).all() and any(c in log.steps.columns for c in cols):
        a, b = log._subject_ranges()[str(subject)]
        for j, c in enumerate(cols):
            if c in log.steps.columns:
                data.module_rewards[:, j] = pd.to_numeric(
                    log.steps[c].iloc[a:b], errors="coerce"
                ).to_numpy(dtype=np.float64)
    return data


def _rhat_tables(rhat, modules) -> dict:
    names = [m.name for m in modules]
    if isinstance(rhat, Mapping):
        missing = [n for n in names if n not in rhat]
        if missing:
            raise UserError(f"rhat: no table for module(s) {missing}; expected one per module")
        tables = [rhat[n] for n in names]
    elif isinstance(rhat, Sequence) or isinstance(rhat, np.ndarray):
        tables = list(rhat)
        if len(tables) != len(names):
            raise UserError(f"rhat: {len(tables)} tables for {len(names)} modules")
    else:
        raise UserError("rhat: expected a dict {module: table} or a list of tables")
    out = {}
    for m, t in zip(modules, tables, strict=True):
        arr = np.asarray(t, dtype=np.float64)
        if arr.shape[0] < m.n_states or arr.shape[1] < m.n_actions:
            raise UserError(
                f"rhat[{m.name!r}]: shape {arr.shape}, expected at least "
                f"({m.n_states}, {m.n_actions})"
            )
        out[m.name] = arr[: m.n_states, : m.n_actions].copy()
    return out


# ---------------------------------------------------------------------- solve
def _solve_least_squares(A: sp.csr_matrix, G: np.ndarray, bounds, nonneg: bool, solver: str):
    import cvxpy as cp

    n = A.shape[1]
    x = cp.Variable(n)
    constraints = []
    if nonneg:
        constraints.append(x >= 0)
    if bounds is not None:
        constraints += [x >= bounds[0], x <= bounds[1]]
    prob = cp.Problem(cp.Minimize(cp.sum_squares(A @ x - G)), constraints)
    t0 = time.perf_counter()
    try:
        prob.solve(solver=solver)
    except cp.error.SolverError as exc:
        from modfit.checks.status import SolverStatusError

        raise SolverStatusError(f"reward decomposition: solver {solver} failed: {exc}") from exc
    elapsed = time.perf_counter() - t0
    check_status(prob.status, "reward decomposition")
    return np.asarray(x.value, dtype=np.float64), str(prob.status), elapsed


def _rms(values: np.ndarray) -> float | None:
    return float(np.sqrt(np.mean(values**2))) if values.size else None


def decompose(
    log,
    *,
    subject: str | None = None,
    bounds: tuple[float, float] | None = None,
    nonneg: bool = False,
    solver: str = "CLARABEL",
    rhat=None,
) -> Decomposition:
    """Decompose the global reward into each module's reward table.

    Parameters
    ----------
    log : BehaviourLog
        Any behaviour log (``modfit.formats.read_log``).
    subject : str, optional
        One subject; default all subjects pooled (the same reward tables).
    bounds : (lo, hi), optional
        Box constraint on every entry.
    nonneg : bool
        Constrain every entry to be >= 0.
    solver : str
        A cvxpy solver for the quadratic program (default ``"CLARABEL"``).
    rhat : dict of str -> array [S, A], or list of arrays in module order, optional
        Online credit-assignment estimates (e.g. ``ModularAgent.reward_estimates()``
        or :func:`online_estimates`) to compare with the batch solution.

    Returns
    -------
    Decomposition

    Raises
    ------
    modfit.checks.SolverStatusError
        If the solver's status is not ``optimal`` (``optimal_inaccurate`` only
        warns).
    modfit.errors.UserError
        For an unknown subject, an empty log or malformed bounds or rhat.

    Notes
    -----
    Only visited entries are variables. Without bounds the solver's answer is
    projected onto the design's row space (LSQR), so that unidentified entries
    take the minimum-norm split: e.g. two always co-active modules share their
    summed reward equally.
    """
    if bounds is not None:
        try:
            lo, hi = (float(b) for b in bounds)
        except (TypeError, ValueError) as exc:
            raise UserError(f"bounds {bounds!r}: expected (lo, hi)") from exc
        if not lo <= hi:
            raise UserError(f"bounds ({lo}, {hi}): expected lo <= hi")
        if nonneg and hi < 0:
            raise UserError(f"bounds ({lo}, {hi}) with nonneg: no feasible reward")
        bounds = (lo, hi)
    modules = log.meta.modules
    names = [m.name for m in modules]
    _, S, A = table_shape(modules)
    subjects = _subjects(log, subject)
    data = [_replay(log, s) for s in subjects]
    design = build_design(data, S, A)
    if design.n_steps == 0 or design.n_entries == 0:
        raise UserError(f"{log.path}: no steps with an active module to decompose")
    x, status, solve_time = _solve_least_squares(
        design.matrix, design.reward, bounds, nonneg, solver
    )
    unconstrained = bounds is None and not nonneg
    t0 = time.perf_counter()
    idf = analyse_design(design.matrix, design.active, project=x if unconstrained else None)
    analysis_time = time.perf_counter() - t0
    notes: list[str] = []
    if idf.projected is not None:
        # identified entries are unchanged by the projection; keep the solver's digits there
        x = np.where(idf.identified, x, idf.projected)
    fitted = design.matrix @ x
    residual = design.reward - fitted
    residual_rms = float(np.sqrt(np.mean(residual**2)))

    ent = design.entries
    visits = design.visits
    tables, ident, n_visits = {}, {}, {}
    for i, m in enumerate(modules):
        tables[m.name] = np.full((m.n_states, m.n_actions), np.nan)
        ident[m.name] = np.zeros((m.n_states, m.n_actions), dtype=bool)
        n_visits[m.name] = np.zeros((m.n_states, m.n_actions), dtype=np.int64)
        sel = ent[:, 0] == i
        s, a = ent[sel, 1], ent[sel, 2]
        tables[m.name][s, a] = x[sel]
        ident[m.name][s, a] = idf.identified[sel]
        n_visits[m.name][s, a] = visits[sel]

    truth_tables = None
    distance_to_truth = None
    n_varies = 0
    known = design.truth_count > 0
    if known.any():
        count = np.maximum(design.truth_count, 1)
        mean = np.where(known, design.truth_sum / count, np.nan)
        var = np.where(known, design.truth_sumsq / count - mean**2, 0.0)
        varies = known & (var > TRUTH_VARIES_TOL * np.maximum(1.0, mean**2))
        n_varies = int(varies.sum())
        truth_tables = {}
        for i, m in enumerate(modules):
            truth_tables[m.name] = np.full((m.n_states, m.n_actions), np.nan)
            sel = ent[:, 0] == i
            truth_tables[m.name][ent[sel, 1], ent[sel, 2]] = mean[sel]
        use = known & idf.identified
        distance_to_truth = _rms(x[use] - mean[use])
        if n_varies:
            notes.append(
                f"{n_varies} entries have a true reward that varies across visits "
                "(stochastic rewards); their truth is the mean over visits"
            )
        if known.sum() < design.n_entries:
            notes.append(f"the true reward is unknown for {int((~known).sum())} entries")

    rhat_tables = None
    distance_to_rhat = None
    if rhat is not None:
        rhat_tables = _rhat_tables(rhat, modules)
        r = np.array([rhat_tables[names[i]][s, a] for i, s, a in ent])
        distance_to_rhat = _rms((x - r)[idf.identified])

    groups = [
        [(names[ent[j, 0]], int(ent[j, 1]), int(ent[j, 2])) for j in g] for g in idf.coactive_groups
    ]
    return Decomposition(
        tables=tables,
        identified=ident,
        n_visits=n_visits,
        truth_tables=truth_tables,
        rank=idf.rank,
        n_entries=idf.n_entries,
        n_steps=design.n_steps,
        residual_rms=residual_rms,
        status=status,
        solve_time=solve_time,
        analysis_time=analysis_time,
        inseparable_modules=[(names[a], names[b]) for a, b in idf.inseparable_modules],
        coactive_groups=groups,
        distance_to_truth=distance_to_truth,
        n_truth_varies=n_varies,
        distance_to_rhat=distance_to_rhat,
        subjects=subjects,
        module_names=names,
        identifiability=idf,
        bounds=bounds,
        nonneg=bool(nonneg),
        rhat_tables=rhat_tables,
        notes=notes,
    )


# ---------------------------------------------------------------------- online
def online_estimates(
    log,
    subject: str | None = None,
    beta: float = 0.1,
    credit: str = "fixed",
    *,
    passes: int = 1,
    config: AgentConfig | None = None,
) -> dict[str, np.ndarray]:
    """Replay only the agent's credit assignment (eqs. 14-16, 20) along a log.

    Each step calls the agent's compiled kernel
    :func:`modfit.kernels.agent.credit_update` with the log's active modules,
    states, actions and global reward, exactly as the learning agent does
    (value learning and action choice play no part in the reward estimates).

    Parameters
    ----------
    log : BehaviourLog
    subject : str, optional
        One subject; default every subject in turn (one agent learning along
        all of them).
    beta : float
        Credit-assignment rate.
    credit : str
        ``"fixed"``, ``"variance"``, ``"noise"``, ``"oracle"`` (needs the
        modules' own rewards) or ``"kalman"``.
    passes : int
        Replay the steps this many times (a longer log with the same visits).
    config : AgentConfig, optional
        Further settings (``r0``, ``p0``, ``sigma_obs2``, ``q``); ``beta`` and
        ``credit`` given here replace its own.

    Returns
    -------
    dict of str -> float64 [S_i, A_i]
        Each module's reward estimates ``rhat_i`` after the replay (never-visited
        entries keep ``r0``).
    """
    if passes < 1:
        raise UserError(f"passes={passes}: expected at least 1")
    cfg = (config or AgentConfig()).with_params(beta=float(beta), credit=credit)
    modules = log.meta.modules
    M, S, A = table_shape(modules)
    hp = cfg.packed()
    code = cfg.credit_code
    n = kalman_size(modules, cfg.credit)
    Q = np.empty((M, S, A))
    R = np.empty_like(Q)
    P = np.empty_like(Q)
    C = np.empty((n, n))
    pend_s = np.empty(M, dtype=np.int64)
    pend_a = np.empty(M, dtype=np.int64)
    kernels.init_state(Q, R, P, C, pend_s, pend_a, hp, code)
    data = [_replay(log, s) for s in _subjects(log, subject)]
    if cfg.credit == "oracle" and any(np.isnan(d.module_rewards[d.active]).any() for d in data):
        raise UserError("credit='oracle' needs every active module's own reward in the log")
    for _ in range(passes):
        for d in data:
            states = np.ascontiguousarray(d.states, dtype=np.int64)
            actions = np.ascontiguousarray(d.actions, dtype=np.int64)
            active = np.ascontiguousarray(d.active, dtype=np.bool_)
            own = np.ascontiguousarray(d.module_rewards, dtype=np.float64)
            G = d.reward
            for t in range(d.n_steps):
                kernels.credit_update(
                    R, P, C, states[t], actions[t], active[t], float(G[t]), own[t], hp, code
                )
    return {m.name: R[i, : m.n_states, : m.n_actions].copy() for i, m in enumerate(modules)}
