"""Speed of the likelihood and of the whole fit job, measured in one run.

Prints

1. ns/step of each model's log-likelihood alone and with its exact gradient,
   through the models' own ``spec.loglik`` / ``spec.loglik_grad`` (a call from
   Python) and as the kernel itself, called from compiled code as the compiled
   optimiser calls it (``benchmarks/compiled_calls.py``), against the plain
   Python reference, for the bandit, the bimanual models and the walkway expert;
2. optimiser evaluations per start and the fit's CPU time on a simulated
   bandit data set (45 subjects x 200 trials in 20 blocks of 10, two arms,
   rewards in {-1, 0, 1, 2}, values reset each block), MLE and MAP: the
   exact gradient with the compiled L-BFGS (what ``modfit fit`` runs) and
   with scipy's L-BFGS-B (``optimizer="scipy"``), and finite differences;
3. the whole process ``python -m modfit fit data.csv --task bandit --columns ...
   --starts 5`` on that data set: the first run with an empty numba cache
   (compiles) and later runs (cached kernels), and the same with
   ``--optimizer scipy`` in the same run;
4. import times: ``modfit --help`` as a process, and importing the fit path.

Sections 3 and 4 run child processes without ``PYTHONDONTWRITEBYTECODE``
(:func:`child_env`): a user's modules are byte-compiled (``pip install``
writes the ``.pyc`` files, an editable install writes them on first import),
while a sandbox or CI that sets it would have every run compile modfit's
modules from source (~0.13 s here).

Run from the root of a checkout: ``python -m benchmarks.likelihood``
(``--quick`` for fewer repetitions); that measures the checkout's modfit,
whose path the first line prints. Every figure comes from this one run; the targets are
issue 8's (kernel <= 15 ns/step alone, <= 40 ns/step with two gradients; the
job <= 1.5 s, goal 0.9 s; imports <= 0.5 s).
"""

from __future__ import annotations

import argparse
import dataclasses
import functools
import os
import resource
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

from benchmarks.compiled_calls import kernel_seconds
from benchmarks.timing import best_of, per_call

ROOT = Path(__file__).resolve().parents[1]
VR = ROOT.parent / "shared" / "data" / "walkway-vr"
COLUMNS = "subject=subject,episode=block,choice=choice,reward=reward"


# -- the simulated bandit data set ------------------------------------------------
def write_bandit_csv(path: Path, n_subjects: int = 45, n_blocks: int = 20, block_len: int = 10,
                     seed: int = 8) -> None:
    """Two-armed bandit choices of delta-rule learners, rewards in {-1, 0, 1, 2}."""
    rng = np.random.default_rng(seed)
    rewards = np.array([-1.0, 0.0, 1.0, 2.0])
    rows = []
    for s in range(n_subjects):
        alpha, tau = rng.uniform(0.15, 0.6), rng.uniform(0.3, 1.5)
        for b in range(n_blocks):
            good = rng.integers(2)
            probs = np.where(np.arange(2)[:, None] == good, [0.1, 0.2, 0.3, 0.4],
                             [0.4, 0.3, 0.2, 0.1])
            Q = np.zeros(2)
            for _ in range(block_len):
                v = Q / tau
                p = np.exp(v - v.max())
                a = int(rng.random() < p[1] / p.sum())
                r = rng.choice(rewards, p=probs[a])
                Q[a] += alpha * (r - Q[a])
                rows.append((s, b, a, r))
    table = np.array(rows)
    np.savetxt(path, table, fmt=["s%d", "%d", "%d", "%d"], delimiter=",",
               header="subject,block,choice,reward", comments="")


# -- 1. kernels ----------------------------------------------------------------------
def learner_case(model_name, log, free=None):
    from modfit.kernels.reference.agent import reference_loglik
    from modfit.models.registry import get_model

    m = get_model(model_name)
    data = m.prepare(log, log.subjects[0])
    spec = m.spec(log.meta)
    theta = spec.defaults
    which = np.array([spec.index(n) for n in free or m.default_free_for(log.meta)],
                     dtype=np.int64)
    cfg = m.config(dict(zip(spec.names, theta, strict=True)))
    mods = m.make_adapter().agent_modules(log.meta.modules, log.meta.shared_actions)[0]
    n_states = [x.n_states for x in mods]
    n_actions = [x.n_actions for x in mods]

    def reference():
        reference_loglik(cfg, n_states, n_actions, data.shared, data.replay)

    return spec, theta, which, data, reference


def expert_case(path):
    from modfit.formats.walkway_vr import read_walkway_vr
    from modfit.kernels.reference import expert as expert_reference
    from modfit.models.registry import get_model

    log = read_walkway_vr(path)
    m = get_model("walkway-expert")
    spec = m.spec(log.meta)
    data = m.prepare(log, log.subjects[0])
    theta = spec.defaults
    which = np.array([spec.index(n) for n in m.default_free_for(log.meta)], dtype=np.int64)
    M = len(data.modules)
    w, g, kappa = theta[:M], theta[M:2 * M], theta[2 * M]
    sign = np.array([-1.0 if n == "obstacle" else 1.0 for n in data.modules])

    def reference():
        expert_reference.step_logp(w, g, sign, kappa, data.D, data.active, data.turns,
                                   data.actions)

    return spec, theta, which, data, reference


def kernel_table(bandit_log, t_min: float) -> None:
    from modfit.simulation import simulate_log

    cases = {"bandit (200 trials, 20 blocks)": learner_case("bandit", bandit_log)}
    for model in ("bimanual-decomposed", "bimanual-joint", "bimanual-credit"):
        settings = {"feedback": "summed"} if model == "bimanual-credit" else None
        log = simulate_log("bimanual", model, n_subjects=1, seed=1, task_settings=settings)
        cases[f"{model} (300 trials)"] = learner_case(model, log)
        if model == "bimanual-credit":
            cases[f"{model} (300, alpha + tau)"] = learner_case(model, log, ("alpha", "tau"))
    if VR.exists():
        cases["walkway-expert (VR subject 31)"] = expert_case(VR / "subj31")
    else:
        print(f"(no walkway VR data at {VR}: expert case skipped)")
    print("1. log-likelihood, CPU ns per step: through the model's spec functions (a Python "
          "call) and the kernel itself,\n   called from compiled code as the compiled optimiser "
          "calls it (targets, for the kernel: value <= 15, value + 2 gradients <= 40)")
    print(f"{'model':34s} {'steps':>6s} {'free':>4s} {'value':>8s} {'value+grad':>11s} "
          f"{'kernel':>7s} {'k+grad':>7s} {'reference':>10s} {'ref/value':>9s}")
    for name, (spec, theta, which, data, reference) in cases.items():
        steps = spec.n_obs(data)
        t_value = per_call(functools.partial(spec.loglik, theta, data), t_min) / steps * 1e9
        if spec.loglik_grad is not None:
            value_and_grad = functools.partial(spec.loglik_grad, theta, data, which)
            t_grad = per_call(value_and_grad, t_min) / steps * 1e9
            grad_text = f"{t_grad:11.1f}"
        else:
            grad_text = f"{'n/a':>11s}"
        inner = kernel_seconds(spec, theta, data, which, t_min)
        inner_text = (f"{inner[0] / steps * 1e9:7.1f} {inner[1] / steps * 1e9:7.1f}"
                      if inner else f"{'n/a':>7s} {'n/a':>7s}")
        t_ref = per_call(reference, t_min / 4) / steps * 1e9
        print(f"{name:34s} {steps:6d} {len(which):4d} {t_value:8.1f} {grad_text} {inner_text} "
              f"{t_ref:10.0f} {t_ref / t_value:8.0f}x")


# -- 2. evaluations per start -----------------------------------------------------------
def evaluations_table(bandit_log) -> None:
    from modfit.fit import prepare_datasets
    from modfit.fitting.optimize import fit_subjects
    from modfit.models.registry import get_model

    m = get_model("bandit")
    spec = m.spec(bandit_log.meta)
    datasets, _, _ = prepare_datasets(m, bandit_log)
    free = m.default_free_for(bandit_log.meta)
    no_gradient = dataclasses.replace(spec, loglik_grad=None)
    # (label, spec, method, optimizer); each method's first row is its ratios' base
    variants = [
        ("MLE, exact, compiled L-BFGS", spec, "mle", "auto"),
        ("MLE, exact, scipy L-BFGS-B", spec, "mle", "scipy"),
        ("MLE, finite differences", no_gradient, "mle", "scipy"),
        ("MAP, exact, compiled L-BFGS", spec, "map", "auto"),
        ("MAP, exact, scipy L-BFGS-B", spec, "map", "scipy"),
    ]
    print(f"\n2. optimiser work per start, bandit, {len(datasets)} subjects x 5 starts, in process "
          "(MAP: the model's declared priors)")
    print(f"{'method, gradient, optimiser':30s} {'values/start':>13s} {'gradients/start':>16s} "
          f"{'sum logpost':>12s} {'fit CPU s':>10s} {'ratio':>6s}")
    first: dict[str, float] = {}
    for label, s, method, optimizer in variants:
        kw = dict(free=free, starts=5, progress=False, method=method, optimizer=optimizer)
        fit_subjects(s, dict(list(datasets.items())[:1]), **kw)
        t0 = time.process_time()
        r = fit_subjects(s, datasets, **kw)
        elapsed = time.process_time() - t0
        base = first.setdefault(method, elapsed)
        ev = r.evaluations()
        logpost = sum(f.logpost for f in r.fits)
        print(f"{label:30s} {ev['mean_fev_per_start']:13.1f} {ev['mean_gev_per_start']:16.1f} "
              f"{logpost:12.3f} {elapsed:10.3f} {elapsed / base:5.1f}x")


# -- 3. the whole process ---------------------------------------------------------------
def child_env(**extra: str) -> dict[str, str]:
    """This process's environment for a child, without ``PYTHONDONTWRITEBYTECODE`` (docstring)."""
    env = {k: v for k, v in os.environ.items() if k != "PYTHONDONTWRITEBYTECODE"}
    return dict(env, **extra)


def child_cpu() -> float:
    usage = resource.getrusage(resource.RUSAGE_CHILDREN)
    return usage.ru_utime + usage.ru_stime


def run_job(csv: Path, out: Path, env: dict, *extra: str) -> tuple[float, float]:
    """Wall and CPU seconds of one ``modfit fit`` process."""
    cmd = [sys.executable, "-m", "modfit", "fit", str(csv), "--task", "bandit", "--columns",
           COLUMNS, "--starts", "5", "--out", str(out), "--force", "--no-progress", *extra]
    cpu0, t0 = child_cpu(), time.perf_counter()
    subprocess.run(cmd, cwd=ROOT, env=env, check=True, capture_output=True)
    return time.perf_counter() - t0, child_cpu() - cpu0


def process_table(csv: Path, tmp: Path, repeats: int) -> None:
    env = child_env(NUMBA_CACHE_DIR=str(tmp / "numba-cache"))
    first, first_cpu = run_job(csv, tmp / "fits.csv", env)
    warm, scipy_runs = [], []
    for _ in range(repeats):  # interleaved, so that both see the same machine
        warm.append(run_job(csv, tmp / "fits.csv", env))
        scipy_runs.append(run_job(csv, tmp / "fits.csv", env, "--optimizer", "scipy"))
    walls, cpus = [w for w, _ in warm], [c for _, c in warm]
    median, cpu = statistics.median(walls), statistics.median(cpus)
    scipy_median = statistics.median(w for w, _ in scipy_runs)
    print("\n3. whole process: python -m modfit fit data.csv --task bandit --columns ... "
          "--starts 5 (45 x 200)")
    if "PYTHONDONTWRITEBYTECODE" in os.environ:
        print("   (PYTHONDONTWRITEBYTECODE is set here; the runs go without it, so that modfit's "
              "modules are byte-compiled as after an install)")
    print(f"   first run, empty numba cache: {first:6.2f} s wall, {first_cpu:6.2f} s CPU "
          f"(compiling: ~{first_cpu - cpu:.2f} s CPU)")
    print(f"   cached kernels, {repeats} runs:    median {median:6.2f} s wall, {cpu:6.2f} s CPU "
          f"(best wall {min(walls):.2f} s)")
    print(f"   the same with --optimizer scipy: median {scipy_median:6.2f} s wall "
          f"({scipy_median / median:.1f}x the compiled optimiser's)")
    job = ["fit", str(csv), "--task", "bandit", "--columns", COLUMNS, "--starts", "5",
           "--out", str(tmp / "fits.csv"), "--force", "--no-progress"]
    print(f"   of {', '.join(HEAVY)} the job loads {heavy_loaded(cli_code(job), env)} "
          "(numba's BLAS check imports scipy.linalg)")
    for what, limit in (("target", 1.5), ("goal", 0.9)):
        verdicts = ", ".join(f"{name} {'met' if t <= limit else 'NOT met'}" for name, t in
                             (("median wall", median), ("best wall", min(walls)),
                              ("median CPU", cpu)))
        print(f"   {what} {limit} s: {verdicts}")
    print("   (other work on the machine only ever adds time: the best run is nearest the code's "
          "own cost, the median is what a user of this machine waits)")


# -- 4. imports ----------------------------------------------------------------------------
def wall(cmd: list[str], repeats: int) -> float:
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        subprocess.run(cmd, cwd=ROOT, env=child_env(), check=True, capture_output=True)
        times.append(time.perf_counter() - t0)
    return min(times)


def import_seconds(module: str, repeats: int) -> tuple[float, float]:
    """Best wall and CPU seconds of ``import module`` in a fresh interpreter."""
    code = ("import time; t, c = time.perf_counter(), time.process_time(); "
            f"import {module}; print(time.perf_counter() - t, time.process_time() - c)")
    runs = [subprocess.run([sys.executable, "-c", code], cwd=ROOT, env=child_env(), check=True,
                           capture_output=True, text=True).stdout.split()
            for _ in range(repeats)]
    return min(float(w) for w, _ in runs), min(float(c) for _, c in runs)


HEAVY = ("numba", "scipy", "pandas")


def heavy_loaded(code: str, env: dict | None = None) -> str:
    """Which of numba, scipy and pandas a fresh interpreter has loaded after ``code``."""
    probe = (f"import sys\n{code}\n"
             f"print(' '.join(m for m in {HEAVY!r} if m in sys.modules) or 'none of them')")
    out = subprocess.run([sys.executable, "-c", probe], cwd=ROOT, env=env or child_env(),
                         check=True, capture_output=True, text=True).stdout
    return out.strip().splitlines()[-1]


def cli_code(args: list[str]) -> str:
    return ("import contextlib, io\nfrom modfit.cli.main import main\n"
            "with contextlib.redirect_stdout(io.StringIO()):\n"
            f"    try:\n        main({args!r})\n    except SystemExit:\n        pass")


def import_table(repeats: int) -> None:
    bare = wall([sys.executable, "-c", "pass"], repeats)
    cpu0 = child_cpu()
    helps = wall([sys.executable, "-m", "modfit", "--help"], repeats)
    helps_cpu = (child_cpu() - cpu0) / repeats
    print(f"\n4. imports (best of {repeats}; target <= 0.5 s)")
    print(f"   python -m modfit --help, whole process: {helps:.3f} s wall, {helps_cpu:.3f} s CPU "
          f"(bare interpreter {bare:.3f} s); of {', '.join(HEAVY)} it loads "
          f"{heavy_loaded(cli_code(['--help']))}")
    print(f"   {'import':39s} {'wall s':>7s} {'CPU s':>7s}  loads")
    for module in ("numpy", "scipy.optimize", "pandas", "numba", "modfit.fitting.optimize",
                   "modfit.fit", "modfit.fit, modfit.models.agent_models"):
        w, c = import_seconds(module, repeats)
        print(f"   {module:39s} {w:7.3f} {c:7.3f}  {heavy_loaded(f'import {module}')}")
    print("   (numba comes with the learner models, which a fit loads first; scipy.optimize "
          "only for fits the compiled optimiser does not run)")


def machine_seconds() -> float:
    """Best of 3 wall seconds of 10^6 pure-Python additions: how fast this machine is.

    Printed so that figures from different machines can be compared.
    """
    def loop() -> None:
        s = 0
        for i in range(1_000_000):
            s += i

    return best_of(loop, 3)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="fewer repetitions")
    args = ap.parse_args()
    t_min = 0.1 if args.quick else 0.5
    repeats = 2 if args.quick else 5
    import modfit
    from modfit.formats.bandit_csv import read_bandit_csv

    print(f"modfit benchmark of {Path(modfit.__file__).parent}, {os.cpu_count()} cores, "
          f"load average {', '.join(f'{v:.1f}' for v in os.getloadavg())}; "
          f"10^6 Python additions take {machine_seconds():.3f} s\n")
    with tempfile.TemporaryDirectory() as tmp_name:
        tmp = Path(tmp_name)
        csv = tmp / "bandit.csv"
        write_bandit_csv(csv)
        log = read_bandit_csv(csv, columns=COLUMNS)
        kernel_table(log, t_min)
        evaluations_table(log)
        process_table(csv, tmp, repeats=3 if args.quick else 7)
    import_table(repeats)


if __name__ == "__main__":
    main()
