"""The modular walker: a generative model of how people walk the walkway, fitted to real trials.

Each recorded sample ``t`` of a trial is a state: position ``p_t``, heading
``h_t`` (direction of the last displacement), the last turn
``r_t = h_t - h_{t-1}``, the last two step lengths ``v_t, v_{t-1}``, the
forward-only progress ``s_t`` along the walkway, and the objects present. The
walker's next step is drawn in two parts (Rothkopf & Ballard's modular
framework: modules with rewards and discounts, summed values, softmax choice):

*Speed* - the step length follows a relaxation toward a preferred speed that
falls to zero at the path's end and drops before bends::

    ell_{t+1} ~ Normal(v_t + relax (v_pref f_t - v_t) + momentum (v_t - v_{t-1}), speed_sd)
    f_t = (1 - exp(-d_end_t / stop_dist)) exp(-bend_slow (1 - cos phi_path_t))

(``d_end``: path length still ahead; ``phi_path``: the angle of the path's
look-ahead point, below.)

*Heading* - a turn ``a`` from a grid of 72 turns (5 degrees apart, relative
to the heading) is drawn from ``(1 - l) softmax(b U) + l / 72``, the lapse
``l = lapse exp(-(ell - MOVE_MIN) / lapse_scale)`` falling with the step length, and::

    U(a) = w_path cos(a - phi_path)                       path module
         + w_target   gamma_target   ** d_target(a)       nearest target in view
         - w_obstacle gamma_obstacle ** d_obstacle(a)     nearest obstacle in view
         + kappa cos(a - rho r_t)                          turn-rate persistence

over a planned move of ``plan_step`` metres in direction ``a``: for a target,
``d(a)`` is the edge distance from the move's end (0 once the move reaches the
disc); for an obstacle, the move's closest approach to its centre minus its
radius, negative where the move cuts into the disc (the deeper, the costlier).
Targets act within the chapter's +-50 degree field of view, obstacles within
``OBSTACLE_FOV_DEG``, both within ``VIEW_RANGE`` metres. The path module values
progress toward the point ``lookahead`` metres further along the walkway than
the walker's forward-only progress (a look-ahead over the coming waypoints):
for a step much shorter than the look-ahead, the chapter's ``w gamma ** d(a)``
toward that point is ``w gamma ** D |log gamma| step cos(a - phi_path)`` up to
a constant, so its reward and discount enter only as one weight, ``w_path``.
The softmax's temperature ``1 / b = (STEP_REF / ell) ** temp_power`` falls with the
step length (weights are in its units at a ``STEP_REF`` = 0.25 m step): in the
recordings a turn's spread falls as one over the step length. Headings of steps
shorter than ``MOVE_MIN`` (standing, swaying) are not scored; their lengths are.

*Attention* (``walkway-walker-attend``, the chapter's module activation one
level down) - instead of the nearest target, the target module pursues one
target at a time, a hidden state ``j`` (a target in view, or none). It is
kept from step to step with probability ``1 - switch`` while it stays in view;
otherwise (and when it is collected or leaves the view) it is chosen again by a
softmax over the targets' values from where the walker stands::

    P(j) = exp(w_target gamma_target ** d_j / attend_temp) / (1 + sum_k exp(...))

(none's value is 0), and only target ``j``'s term enters ``U``. The likelihood
sums over ``j`` with the forward algorithm (:mod:`modfit.kernels.walker_attention`);
a route predicted from a sample starts from the attention's distribution given
the person's turns so far (:meth:`WalkerModel.attention_at`).

The likelihood of a trial is the product over its steps of the speed density
and the heading probability; the simulator (:meth:`WalkerModel.predict_route`,
:meth:`WalkerModel.walk_trial`) steps the same kernels
(:mod:`modfit.kernels.walker`). Every setting in capitals below is modfit's
own (none is the chapter's, except the targets' field of view).
"""

from __future__ import annotations

import math
import numbers
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from modfit.errors import ModelSpecError
from modfit.kernels import walker as kw
from modfit.kernels import walker_attention as kwa
from modfit.models.parameters import Parameter
from modfit.models.spec import ModelSpec

GRID_DEG = np.arange(-35, 37) * 5.0
"""Candidate turns (degrees, relative to the heading): -175 .. 180 in steps of 5."""
GRID = np.radians(GRID_DEG)
MOVE_MIN = 0.05
"""Steps shorter than this (m) have no scored heading (their direction is sway and noise)."""
HEADING_MIN = 0.02
"""A displacement shorter than this (m) keeps the previous heading."""
TARGET_FOV_DEG = 50.0
"""Targets act within this angle either side of the heading (the chapter's field of view)."""
OBSTACLE_FOV_DEG = 70.0
"""Obstacles act within this angle either side of the heading (modfit's own, chosen by the
summed log-likelihood of the 20 fits of the shared walkers' training trials over 50-180
degrees: +-70 beats the chapter's +-50 by 20; ``docs/walker.md``)."""
VIEW_RANGE = 4.0
"""... and within this centre distance (m)."""
NEAREST_ONLY = True
"""Each of the target and obstacle modules looks at its nearest object in view (the chapter's
modules track one object each); otherwise every object in view adds its term."""
PROGRESS_BACK, PROGRESS_AHEAD = 0.3, 1.0
"""Window (m of arc length, behind and ahead) in which forward-only progress is sought."""
PROGRESS_JUMP = 0.3
"""Progress jumps past the window to a centre-line point within this distance (m) of the
walker and nearer than the window's by more than this."""
START_WINDOW = 1.5
"""The first sample's progress is sought within this arc length of the path's start."""
STOP_RADIUS = 0.5
"""Whole-trial walks end within this distance (m) of the path's last point, or of the path's
end in progress along it."""
TARGET_RADIUS, OBSTACLE_RADIUS = 0.2134, 0.1753
"""Object radii of the original study (target radius includes the trigger distance)."""

SETTINGS = {
    "turn_grid_deg": [float(GRID_DEG[0]), float(GRID_DEG[-1]), 5.0],
    "move_min_m": MOVE_MIN, "heading_min_m": HEADING_MIN, "target_fov_deg": TARGET_FOV_DEG,
    "obstacle_fov_deg": OBSTACLE_FOV_DEG,
    "view_range_m": VIEW_RANGE, "nearest_object_only": NEAREST_ONLY,
    "progress_window_m": [PROGRESS_BACK, PROGRESS_AHEAD],
    "progress_jump_m": PROGRESS_JUMP,
    "start_window_m": START_WINDOW, "stop_radius_m": STOP_RADIUS,
    "target_radius_m": TARGET_RADIUS, "obstacle_radius_m": OBSTACLE_RADIUS,
    "temperature_step_ref_m": kw.STEP_REF,
}

_PARAMETERS = (
    Parameter("w_path", 0.0, 200.0, 5.0, "gamma(2, 0.2)",
              "path module weight: pull toward the look-ahead point"),
    Parameter("lookahead", 0.2, 6.0, 1.5, "gamma(3, 2)",
              "look-ahead along the walkway (m)"),
    Parameter("w_target", 0.0, 500.0, 1.0, "gamma(1.5, 0.1)", "target module reward"),
    Parameter("gamma_target", 0.001, 0.999, 0.5, "beta(2, 2)", "target discount (per m)"),
    Parameter("w_obstacle", 0.0, 500.0, 1.0, "gamma(1.5, 0.1)", "obstacle module reward"),
    Parameter("gamma_obstacle", 0.001, 0.999, 0.5, "beta(2, 2)", "obstacle discount (per m)"),
    Parameter("kappa", 0.0, 500.0, 20.0, "gamma(2, 0.05)",
              "turning cost: concentration around the persisting turn"),
    Parameter("rho", -0.5, 1.5, 0.4, "normal(0.4, 0.5)",
              "turn-rate persistence: share of the last turn carried on"),
    Parameter("lapse", 0.0, 1.0, 0.03, "beta(1, 10)",
              "share of turns drawn uniformly, at the moving threshold"),
    Parameter("v_pref", 0.01, 1.5, 0.2, "gamma(4, 20)", "preferred speed (m per sample)"),
    Parameter("relax", 0.0, 1.0, 0.1, "beta(2, 8)", "relaxation rate toward the preferred speed"),
    Parameter("momentum", -0.95, 0.95, 0.2, "normal(0, 0.5)",
              "share of the last change of speed carried on"),
    Parameter("stop_dist", 0.05, 10.0, 1.0, "gamma(2, 2)",
              "distance scale of slowing to a stop at the path's end (m)"),
    Parameter("speed_sd", 0.001, 0.5, 0.03, "gamma(2, 50)", "sd of the step length (m)"),
    Parameter("bend_slow", 0.0, 100.0, 0.5, "gamma(1.5, 1)",
              "slowing for the bend ahead (per unit 1 - cos of the look-ahead angle)"),
    Parameter("plan_step", 0.05, 2.0, 0.5, "gamma(4, 8)",
              "planning step (m): targets and obstacles are valued after a move this long"),
    Parameter("lapse_scale", 0.005, 10.0, 0.1, "gamma(2, 10)",
              "step length (m) over which the lapse falls by e past the moving threshold"),
    Parameter("switch", 0.0, 1.0, 0.1, "beta(1, 5)",
              "attention: chance per step that the target module chooses its target again"),
    Parameter("attend_temp", 0.01, 100.0, 1.0, "gamma(2, 1)",
              "attention: temperature of the softmax over the targets' values"),
    Parameter("temp_power", 0.0, 4.0, 2.0, "gamma(4, 2)",
              "the turn's softmax temperature is (0.25 m / step length) ** temp_power"),
)
ATTENTION_PARAMS = ("switch", "attend_temp")
"""Parameters of the target module's attention (unused by the nearest-target walker)."""
assert tuple(p.name for p in _PARAMETERS) == kw.PARAMS


def _radii() -> np.ndarray:
    r = np.empty(2)
    r[kw.TARGET] = TARGET_RADIUS
    r[kw.OBSTACLE] = OBSTACLE_RADIUS
    return r


def fields_of_view() -> np.ndarray:
    """Each object kind's field of view (radians either side of the heading), by kind."""
    f = np.empty(2)
    f[kw.TARGET] = math.radians(TARGET_FOV_DEG)
    f[kw.OBSTACLE] = math.radians(OBSTACLE_FOV_DEG)
    return f


def touched(xy, objects, radius: float) -> int:
    """How many of ``objects`` the polyline ``xy`` touches: the whole-trial walks' rule (a
    segment within ``radius`` of the centre, each object counted once)."""
    xy = np.asarray(xy, dtype=float).reshape(-1, 2)
    objs = np.ascontiguousarray(np.asarray(objects, dtype=float).reshape(-1, 2))
    alive = np.ones(objs.shape[0], dtype=np.bool_)
    n = 0
    for k in range(xy.shape[0] - 1):
        n += kw._touch(xy[k, 0], xy[k, 1], xy[k + 1, 0], xy[k + 1, 1], objs, alive, radius)
    return n


def path_arrays(waypoints) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``(x, z, cumulative arc length)`` of a path, as the kernels read it."""
    wp = np.ascontiguousarray(np.asarray(waypoints, dtype=float).reshape(-1, 2))
    cum = np.concatenate([[0.0], np.cumsum(np.hypot(*np.diff(wp, axis=0).T))])
    return np.ascontiguousarray(wp[:, 0]), np.ascontiguousarray(wp[:, 1]), cum


@dataclass(frozen=True, eq=False)
class TrialStates:
    """Each sample's heading (radians) and forward-only progress, from that sample and earlier."""

    heading: np.ndarray  # [N]
    progress: np.ndarray  # [N]
    wx: np.ndarray
    wz: np.ndarray
    cum: np.ndarray

    @property
    def path_length(self) -> float:
        return float(self.cum[-1])


def trial_states(trial) -> TrialStates:
    """Headings and progress of every sample of a recorded trial (``WalkwayTrial``).

    Both are causal: sample ``t``'s values use samples ``0..t`` only (so a
    route predicted from ``t`` sees nothing later). The first sample's heading
    is the file's heading; later ones the direction of the last displacement of
    at least ``HEADING_MIN``.
    """
    xy = trial.xy
    N = xy.shape[0]
    H = np.empty(N)
    H[0] = math.radians(float(trial.heading[0]))
    for t in range(1, N):
        dx, dz = xy[t] - xy[t - 1]
        H[t] = math.atan2(dz, dx) if math.hypot(dx, dz) >= HEADING_MIN else H[t - 1]
    wx, wz, cum = path_arrays(trial.waypoints)
    S = np.empty(N)
    S[0] = kw.track_progress(wx, wz, cum, xy[0, 0], xy[0, 1], 0.0, 0.0, START_WINDOW, 0.0)
    for t in range(1, N):
        S[t] = kw.track_progress(wx, wz, cum, xy[t, 0], xy[t, 1], S[t - 1], PROGRESS_BACK,
                                 PROGRESS_AHEAD, PROGRESS_JUMP)
    return TrialStates(H, S, wx, wz, cum)


@dataclass
class WalkerData:
    """Recorded steps (a subject, or subject and condition) as the likelihood kernel reads them."""

    px: np.ndarray
    pz: np.ndarray
    h: np.ndarray
    r: np.ndarray
    ell: np.ndarray
    v: np.ndarray
    v2: np.ndarray
    s: np.ndarray
    d_end: np.ndarray
    act: np.ndarray
    moving: np.ndarray
    trial_of: np.ndarray
    wp_ptr: np.ndarray
    wx: np.ndarray
    wz: np.ndarray
    wcum: np.ndarray
    obj_ptr: np.ndarray
    obj_c: np.ndarray
    obj_phi: np.ndarray
    obj_kind: np.ndarray
    obj_id: np.ndarray | None = None  # [K] a target's identity in its trial (with attention;
    # -1: an obstacle, or any object without attention)
    n_ids: int = 0  # identities per trial, at most
    sample: np.ndarray | None = None  # [T] sample index of each step in its trial
    subject: str = ""
    attention: bool = False  # every target in view is a candidate (else the nearest only)

    @property
    def n_obs(self) -> int:
        return int(self.px.shape[0])

    def episode_index(self) -> np.ndarray:
        return self.trial_of


def turn_index(turn_rad) -> np.ndarray:
    """Index of the grid turn nearest to each turn (radians; wrapped first)."""
    step = float(GRID_DEG[1] - GRID_DEG[0])
    half = int(round(180.0 / step))  # -180 counts as +180, the grid's last turn
    t = (np.asarray(turn_rad, dtype=float) + math.pi) % (2 * math.pi) - math.pi
    k = np.rint(np.degrees(t) / step).astype(np.int64)
    k = np.where(k <= -half, half, k)
    return k - int(round(GRID_DEG[0] / step))


ID_TOL = 1e-6
"""Two objects of a trial within this distance (m) of each other are the same object."""


def object_ids(per_sample) -> list[np.ndarray]:
    """Each sample's objects' identities within a trial (``per_sample[t]``'s rows, e.g.
    ``trial.targets``).

    An object keeps its identity while it stays in the scene; identities are
    numbered in the order objects first appear (sample 0's rows are 0, 1, ...).
    """
    known = np.empty((0, 2))
    out = []
    for T_ in per_sample:
        T_ = np.asarray(T_, dtype=float).reshape(-1, 2)
        if known.shape[0]:
            gap = np.abs(T_[:, None, :] - known[None, :, :]).max(axis=2)
            near = gap.argmin(axis=1)
            found = gap[np.arange(T_.shape[0]), near] <= ID_TOL
        else:
            near = np.zeros(T_.shape[0], dtype=np.int64)
            found = np.zeros(T_.shape[0], dtype=bool)
        ids = np.where(found, near, -1).astype(np.int64)
        for i in np.flatnonzero(~found):
            ids[i] = known.shape[0]
            known = np.vstack([known, T_[i]])
        out.append(ids)
    return out


def target_ids(trial) -> list[np.ndarray]:
    """:func:`object_ids` of the trial's targets."""
    return object_ids(trial.targets)


def walker_data(trials, subject: str = "", attention: bool = False) -> WalkerData:
    """The steps of ``trials`` (WalkwayTrial objects) in the kernels' arrays.

    Steps are samples ``t = 2 .. N - 2`` of each trial (each needs two earlier
    samples and the next one). Each step's objects are the targets in view
    (with ``attention`` every one of them, else the nearest) and then the
    nearest obstacle in view.
    """
    cols: dict[str, list] = {k: [] for k in (
        "px", "pz", "h", "r", "ell", "v", "v2", "s", "d_end", "turn", "trial_of", "sample")}
    wp_ptr = [0]
    wxs, wzs, cums = [], [], []
    obj_ptr = [0]
    obj_c: list[float] = []
    obj_phi: list[float] = []
    obj_kind: list[int] = []
    obj_id: list[int] = []
    n_ids = 0
    fov = fields_of_view()
    buf_c = np.empty(512)
    buf_phi = np.empty(512)
    buf_kind = np.empty(512, dtype=np.int64)
    buf_idx = np.empty(512, dtype=np.int64)
    for i, trial in enumerate(trials):
        st = trial_states(trial)
        ids = target_ids(trial) if attention else None  # only the attention reads them
        if ids is not None:
            n_ids = max([n_ids] + [int(x.max()) + 1 for x in ids if x.size])
        xy = trial.xy
        N = xy.shape[0]
        step = np.hypot(*np.diff(xy, axis=0).T)
        for t in range(2, N - 1):
            dx, dz = xy[t + 1] - xy[t]
            cols["px"].append(xy[t, 0])
            cols["pz"].append(xy[t, 1])
            cols["h"].append(st.heading[t])
            cols["r"].append(kw.wrap(st.heading[t] - st.heading[t - 1]))
            cols["ell"].append(step[t])
            cols["v"].append(step[t - 1])
            cols["v2"].append(step[t - 2])
            cols["s"].append(st.progress[t])
            cols["d_end"].append(st.path_length - st.progress[t])
            cols["turn"].append(math.atan2(dz, dx) - st.heading[t])
            cols["trial_of"].append(i)
            cols["sample"].append(t)
            T_ = trial.targets[t]
            O_ = trial.obstacles[t]
            need = T_.shape[0] + O_.shape[0]
            if need > buf_c.shape[0]:
                buf_c = np.empty(need)
                buf_phi = np.empty(need)
                buf_kind = np.empty(need, dtype=np.int64)
                buf_idx = np.empty(need, dtype=np.int64)
            nc = kw.objects_in_view(xy[t, 0], xy[t, 1], st.heading[t], T_,
                                    np.ones(T_.shape[0], np.bool_), fov[kw.TARGET], VIEW_RANGE,
                                    kw.TARGET,
                                    NEAREST_ONLY and not attention, buf_c, buf_phi, buf_kind,
                                    buf_idx, 0)
            n = kw.objects_in_view(xy[t, 0], xy[t, 1], st.heading[t], O_,
                                   np.ones(O_.shape[0], np.bool_), fov[kw.OBSTACLE],
                                   VIEW_RANGE, kw.OBSTACLE,
                                   NEAREST_ONLY, buf_c, buf_phi, buf_kind, buf_idx, nc)
            obj_c.extend(buf_c[:n])
            obj_phi.extend(buf_phi[:n])
            obj_kind.extend(buf_kind[:n])
            obj_id.extend(ids[t][buf_idx[:nc]] if ids is not None else [-1] * nc)
            obj_id.extend([-1] * (n - nc))
            obj_ptr.append(len(obj_c))
        wxs.append(st.wx)
        wzs.append(st.wz)
        cums.append(st.cum)
        wp_ptr.append(wp_ptr[-1] + len(st.wx))
    if not cols["px"]:
        raise ModelSpecError(f"subject {subject!r}: no trial has the 4 samples a step needs")
    f = {k: np.ascontiguousarray(np.asarray(v, dtype=float)) for k, v in cols.items()}
    return WalkerData(
        px=f["px"], pz=f["pz"], h=f["h"], r=f["r"], ell=f["ell"], v=f["v"], v2=f["v2"],
        s=f["s"], d_end=f["d_end"], act=turn_index(f["turn"]), moving=f["ell"] >= MOVE_MIN,
        trial_of=f["trial_of"].astype(np.int64), wp_ptr=np.asarray(wp_ptr, dtype=np.int64),
        wx=np.concatenate(wxs), wz=np.concatenate(wzs), wcum=np.concatenate(cums),
        obj_ptr=np.asarray(obj_ptr, dtype=np.int64), obj_c=np.asarray(obj_c, dtype=float),
        obj_phi=np.asarray(obj_phi, dtype=float), obj_kind=np.asarray(obj_kind, dtype=np.int64),
        obj_id=np.asarray(obj_id, dtype=np.int64), n_ids=int(n_ids),
        sample=f["sample"].astype(np.int64), subject=str(subject), attention=bool(attention))


_NO_ALPHA = np.empty((0, 1))
_NO_STEPS = np.empty(0)


def _loglik(theta, data: WalkerData, want_grad: bool, grad: np.ndarray,
            alpha: np.ndarray | None = None, steps: np.ndarray | None = None) -> float:
    th = np.ascontiguousarray(theta, dtype=float)
    if data.attention:
        keep = alpha is not None
        return kwa.attention_loglik(
            th, GRID, data.px, data.pz, data.h, data.r, data.ell, data.v, data.v2, data.s,
            data.d_end, data.act, data.moving, data.trial_of, data.wp_ptr, data.wx, data.wz,
            data.wcum, data.obj_ptr, data.obj_c, data.obj_phi, data.obj_kind, data.obj_id,
            data.n_ids, _RADII, MOVE_MIN, want_grad, grad, keep,
            alpha if keep else _NO_ALPHA, steps if keep else _NO_STEPS)
    return kw.walker_loglik(
        th, GRID, data.px, data.pz, data.h, data.r,
        data.ell, data.v, data.v2, data.s, data.d_end, data.act, data.moving, data.trial_of,
        data.wp_ptr, data.wx, data.wz, data.wcum, data.obj_ptr, data.obj_c, data.obj_phi,
        data.obj_kind, _RADII, MOVE_MIN, want_grad, grad)


_RADII = _radii()


def loglik(theta, data: WalkerData) -> float:
    """Log-likelihood of ``data`` at the natural-scale parameter vector ``theta``."""
    return float(_loglik(theta, data, False, np.empty(kw.N_PARAMS)))


def loglik_grad(theta, data: WalkerData, which) -> tuple[float, np.ndarray]:
    """Log-likelihood and its exact gradient with respect to ``theta[which]``."""
    g = np.empty(kw.N_PARAMS)
    ll = _loglik(theta, data, True, g)
    return float(ll), g[np.asarray(which, dtype=np.int64)]


def _from_source(log, subject: str):
    """The recorded trials of ``subject`` behind a walkway-vr log."""
    from modfit.formats.walkway_trials import read_walkway_trials

    source = str(getattr(log.meta, "source", "") or "")
    if source.startswith("recording:"):
        return _from_recording(log, subject, source.split(":", 1)[1])
    if not source.startswith("walkway-vr:"):
        raise ModelSpecError(
            f"{log.path}: the walker model needs the recorded scenes (every object at every "
            "sample), which only the walkway VR recordings hold; fit the walkway-vr folder "
            "(subjSS/SS_TRIAL_TASK.data) itself")
    root = Path(source.split(":", 1)[1])
    rows = log.steps
    mine = rows[rows["subject"].astype(str) == str(subject)]
    if mine.empty:
        raise ModelSpecError(f"{log.path}: subject {subject!r} has no steps")
    wanted = sorted({int(t) for t in mine["info_trial"]})
    trials = read_walkway_trials(root, subjects=[subject])
    missing = [t for t in wanted if (str(subject), t) not in trials]
    if missing:
        raise ModelSpecError(f"{root}: trials {missing} of subject {subject} are no longer there")
    return [trials[(str(subject), t)] for t in wanted]


def _from_recording(log, subject: str, path: str):
    """The trials of ``subject`` behind a log read from a foreign recording through a map."""
    from modfit.formats.recording_log import read_recording_trials

    rec = (log.meta.settings or {}).get("recording") or {}
    if not isinstance(rec, dict) or not rec.get("map"):
        raise ModelSpecError(f"{log.path}: the log says it was read from the recording {path} "
                             "but not through which map (settings.recording.map)")
    rows = log.steps
    mine = rows[rows["subject"].astype(str) == str(subject)]
    if mine.empty:
        raise ModelSpecError(f"{log.path}: subject {subject!r} has no steps")
    wanted = sorted({int(t) for t in mine["info_trial"]})
    trials = read_recording_trials(path, rec["map"],
                                   allow_truncated=bool(rec.get("allow_truncated")),
                                   subjects=[subject])
    missing = [t for t in wanted if (str(subject), t) not in trials]
    if missing:
        raise ModelSpecError(f"{path}: trials {missing} of subject {subject} are no longer there")
    return [trials[(str(subject), t)] for t in wanted]


@dataclass(frozen=True)
class WalkerModel:
    """The modular walker, declared as data (see the module's docstring)."""

    name: str = "walkway-walker"
    description: str = ("modular walker: path, target and obstacle modules in view, "
                        "turn-rate persistence, a speed process; predicts routes")
    kind: str = "expert"
    tasks: tuple[str, ...] = ("walkway-vr",)
    attention: bool = False
    """The target module pursues one of the targets in view, a hidden state chosen by a
    softmax over their values (else it looks at the nearest target in view)."""

    @property
    def fit_by_condition(self) -> bool:
        return True

    @property
    def parameter_names(self) -> tuple[str, ...]:
        return kw.PARAMS

    def parameters_for(self, meta=None) -> tuple[Parameter, ...]:
        return _PARAMETERS

    def default_free_for(self, meta=None) -> tuple[str, ...]:
        """Every parameter but ``lookahead`` and ``plan_step``, held at 1.5 m and 0.5 m
        (and, without attention, its two unused parameters).

        Fitted from two or three trials the look-ahead's likelihood is flat
        over 1-5 m and its maximum generalises badly (on the shared walkers a
        fit at 5.3 m was 0.02 log-likelihood per step better in sample and
        1.5x worse on held-out routes); the planning step is Zhang et al.'s
        grid cell. ``--free`` can still fit either.
        """
        held = {"lookahead", "plan_step"} | (set() if self.attention else set(ATTENTION_PARAMS))
        return tuple(n for n in kw.PARAMS if n not in held)

    def check_log(self, log) -> None:
        if log.meta.task not in self.tasks:
            raise ModelSpecError(
                f"model {self.name!r} is for walkway VR recordings; {log.path} holds a "
                f"{log.meta.task!r} log")

    def prepare(self, log, subject: str) -> WalkerData:
        return walker_data(_from_source(log, subject), subject=str(subject),
                           attention=self.attention)

    def spec(self, meta=None) -> ModelSpec:
        return ModelSpec(name=self.name, parameters=_PARAMETERS, loglik=loglik,
                         description=self.description, n_obs=lambda d: d.n_obs,
                         loglik_grad=loglik_grad)

    def theta(self, params: dict) -> np.ndarray:
        """The parameter vector of ``params`` (defaults for the names it lacks)."""
        unknown = sorted(set(params) - set(kw.PARAMS))
        if unknown:
            raise ModelSpecError(f"model {self.name!r} has no parameter {unknown}; its "
                                 f"parameters: {', '.join(kw.PARAMS)}")
        out = np.array([float(params.get(p.name, p.default)) for p in _PARAMETERS])
        for p, x in zip(_PARAMETERS, out, strict=True):
            if not (p.lower <= x <= p.upper):
                raise ModelSpecError(f"{p.name}={x:g} is outside [{p.lower:g}, {p.upper:g}]")
        return out

    def step_logprobs(self, params: dict, data: WalkerData) -> np.ndarray:
        """Per step: log density of its length plus log probability of its turn (if moving),
        given the steps before it (with attention, the turn's probability sums over the
        attended target given the earlier turns)."""
        th = self.theta(params)
        g = np.empty(kw.N_PARAMS)
        if data.attention:
            out = np.empty(data.n_obs)
            _loglik(th, data, False, g, np.empty((data.n_obs, data.n_ids + 1)), out)
            return out
        out = np.empty(data.n_obs)
        for t in range(data.n_obs):
            one = _slice(data, t)
            out[t] = _loglik(th, one, False, g)
        return out

    def attention_at(self, params: dict, trial, origin: int) -> np.ndarray | None:
        """The target module's attention at sample ``origin``, from samples ``<= origin``.

        Probabilities over ``trial.targets[origin]``'s rows and, last, none:
        the forward algorithm's distribution after the turn into ``origin``
        (zeros where no turn has been seen: a fresh choice). None without
        attention. Computed on the trial cut after ``origin``.
        """
        if not self.attention:
            return None
        from modfit.formats.walkway_trials import trial_up_to

        o = int(origin)
        return self._attention_rows(params, trial_up_to(trial, o))[o]

    def attention_series(self, params: dict, trial) -> list[np.ndarray] | None:
        """:meth:`attention_at` of every sample of ``trial``, from one forward pass.

        Row ``o`` uses samples ``<= o`` only (the forward algorithm's
        distribution after the turn into ``o``), so it equals
        ``attention_at(params, trial, o)``.
        """
        return self._attention_rows(params, trial) if self.attention else None

    def _attention_rows(self, params: dict, trial) -> list[np.ndarray]:
        out = [np.zeros(np.asarray(T_).reshape(-1, 2).shape[0] + 1) for T_ in trial.targets]
        if trial.n_samples < 4:
            return out
        data = walker_data([trial], attention=True)
        alpha = np.empty((data.n_obs, data.n_ids + 1))
        _loglik(self.theta(params), data, False, np.empty(kw.N_PARAMS), alpha,
                np.empty(data.n_obs))
        ids = target_ids(trial)
        assert data.sample is not None  # walker_data always records it
        for row, sample in enumerate(data.sample):
            o = int(sample) + 1  # the step from sample o - 1 turned into o
            out[o][:-1] = alpha[row, ids[o]]
            out[o][-1] = alpha[row, -1]
        return out

    # -- the simulator -----------------------------------------------------------
    def start_state(self, trial, origin: int, states: TrialStates | None = None) -> tuple:
        """``(x, z, h, h_prev, v, v_prev, s)`` at sample ``origin``, from samples ``<= origin``."""
        st = trial_states(trial) if states is None else states
        o = int(origin)
        if not 0 <= o < trial.n_samples:
            raise ModelSpecError(f"{trial.file}: sample {o} is outside 0..{trial.n_samples - 1}")
        xy = trial.xy
        v = float(np.hypot(*(xy[o] - xy[o - 1]))) if o >= 1 else 0.0
        v2 = float(np.hypot(*(xy[o - 1] - xy[o - 2]))) if o >= 2 else v
        h_prev = st.heading[o - 1] if o >= 1 else st.heading[o]
        return (float(xy[o, 0]), float(xy[o, 1]), float(st.heading[o]), float(h_prev), v, v2,
                float(st.progress[o]))

    def _walk(self, theta, trial, state, n_steps, sampled, rng, stop, targets=None,
              obstacles=None, states=None, attention=None):
        st = trial_states(trial) if states is None else states
        n = int(n_steps)
        xy = np.empty((n + 1, 2))
        hh = np.empty(n + 1)
        U = rng.uniform(0.0, 1.0, n) if sampled else np.zeros(n)
        Z = rng.standard_normal(n) if sampled else np.zeros(n)
        att_u = (rng.uniform(0.0, 1.0, (max(n, 1), 3)) if sampled and self.attention
                 else np.zeros((max(n, 1), 3)))
        att0 = (np.zeros(targets.shape[0] + 1) if attention is None
                else np.ascontiguousarray(attention, dtype=float))
        res = kw.walker_walk(
            theta, GRID, *state, targets, obstacles, st.wx, st.wz, st.cum, n, bool(sampled),
            U, Z, fields_of_view(), VIEW_RANGE, NEAREST_ONLY, _RADII, PROGRESS_BACK,
            PROGRESS_AHEAD, PROGRESS_JUMP, MOVE_MIN, HEADING_MIN, STOP_RADIUS if stop else 0.0,
            self.attention, att0, att_u, xy, hh)
        return xy, res

    def predict_route(self, params: dict, trial, origin: int, n_steps: int,
                      states: TrialStates | None = None, attention=None) -> np.ndarray:
        """The predicted positions ``[n_steps + 1, 2]`` from sample ``origin`` (row 0 is it).

        The prediction rule (fixed): the expected-heading walk - each step
        takes the speed process's expected length and the circular mean of the
        turn distribution (with attention, of its mixture over the attended
        target, which starts from :meth:`attention_at` and follows the
        attention's dynamics) - through the scene as it stands at ``origin``
        (objects present then; those the walk touches are gone after). Only
        samples up to ``origin`` are used. ``attention`` may pass
        :meth:`attention_at`'s result, computed once.
        """
        theta = self.theta(params)
        st = trial_states(trial) if states is None else states
        state = self.start_state(trial, origin, st)
        o = int(origin)
        if attention is None:
            attention = self.attention_at(params, trial, o)
        xy, _ = self._walk(theta, trial, state, n_steps, False, None, False,
                           trial.targets[o], trial.obstacles[o], st, attention)
        return xy

    def walk_trial(self, params: dict, trial, n_walks: int, seed, max_steps: int | None = None
                   ) -> dict:
        """Sampled whole-trial walks: from the trial's third sample until the path's end.

        Each walk starts in the person's state at sample 2 (the first with a
        last turn), in the scene as it stands there, and ends within
        ``STOP_RADIUS`` of the path's last point or when its progress is within
        ``STOP_RADIUS`` of the path's end, or after ``max_steps`` (default: three
        times the person's samples).

        Returns
        -------
        dict
            ``xy [K, S + 1, 2]``, ``n_steps [K]``, ``targets [K]``, ``obstacles [K]``,
            ``reached_end [K]`` (bool).
        """
        theta = self.theta(params)
        st = trial_states(trial)
        o = min(2, trial.n_samples - 1)
        state = self.start_state(trial, o, st)
        S = int(max_steps if max_steps is not None else 3 * trial.n_samples)
        rng = np.random.default_rng(seed)
        K = int(n_walks)
        xy = np.empty((K, S + 1, 2))
        out = {k: np.empty(K, dtype=np.int64) for k in ("n_steps", "targets", "obstacles")}
        for k in range(K):
            xy[k], (taken, n_t, n_o) = self._walk(theta, trial, state, S, True, rng, True,
                                                  trial.targets[o], trial.obstacles[o], st)
            out["n_steps"][k], out["targets"][k], out["obstacles"][k] = taken, n_t, n_o
        reached = out["n_steps"] < S  # the walk stopped at the path's end
        return {"xy": xy, "reached_end": reached, **out}

    # -- the model protocol (modfit.protocol.Model) -------------------------------
    def simulation_values(self, task_name: str, task, params: dict) -> dict:
        """The walker simulates recorded scenes (:meth:`walk_trial`), not the synthetic task."""
        if task_name != "walkway-vr":
            raise ModelSpecError(
                f"model {self.name!r} walks recorded walkway scenes: use 'modfit predict FOLDER "
                "--queries' or WalkerModel.walk_trial, not 'modfit simulate'")
        for name, value in params.items():
            if isinstance(value, bool) or not isinstance(value, numbers.Real):
                raise ModelSpecError(f"{name}={value}: expected a number, got {value!r}")
        th = self.theta(params)
        return dict(zip(kw.PARAMS, th.tolist(), strict=True))

    def simulate(self, task, values: dict, n_episodes: int, seed):
        raise ModelSpecError(f"model {self.name!r} walks recorded scenes only (walk_trial)")

    def simulated_params(self, values: dict) -> dict:
        return dict(values)

    def simulation_record(self, values: dict) -> None:
        return None


def _slice(data: WalkerData, t: int) -> WalkerData:
    """Step ``t`` of ``data`` alone (for per-step scores)."""
    o0, o1 = int(data.obj_ptr[t]), int(data.obj_ptr[t + 1])
    one = slice(t, t + 1)
    return WalkerData(
        px=data.px[one], pz=data.pz[one], h=data.h[one], r=data.r[one], ell=data.ell[one],
        v=data.v[one], v2=data.v2[one], s=data.s[one], d_end=data.d_end[one],
        act=data.act[one], moving=data.moving[one], trial_of=data.trial_of[one],
        wp_ptr=data.wp_ptr, wx=data.wx, wz=data.wz, wcum=data.wcum,
        obj_ptr=np.array([0, o1 - o0], dtype=np.int64), obj_c=data.obj_c[o0:o1],
        obj_phi=data.obj_phi[o0:o1], obj_kind=data.obj_kind[o0:o1])


WALKER_MODELS = {
    "walkway-walker": WalkerModel(),
    "walkway-walker-attend": WalkerModel(
        name="walkway-walker-attend", attention=True,
        description=("modular walker whose target module pursues one target in view at a "
                     "time (attention: a hidden state, softmax over the targets' values); "
                     "otherwise as walkway-walker")),
}
