"""HGAT-VB, HGAT-AC and HGAT-MAPPO (``algo=mappo model=hgat``) against TorchRL's multi-agent baselines (MAPPO, IPPO,
IQL, QMIX) on VMAS discovery, VMAS simple_tag and UAV recon (N = 20), at equal frame budgets (issues #11, #19).

    python benchmarks/vmas_baselines.py --frames F [--seeds 3] [--episodes 64] [--out DIR] [--workers 2]
        [--tasks discovery simple_tag uav_recon] [--methods hgat_vb ... qmix] [--epsilon 0] [--set key=value ...]

Resumable over several sittings: every (task, method, seed) trains with the CLI (``torchrl-hgat train``) into
``DIR/runs/TASK_METHOD_sSEED``, ``--workers`` runs at a time (subprocesses, one torch thread each); a run whose
``summary.json`` says it reached ``--frames`` is skipped, an interrupted one resumes from its checkpoint, and
every evaluation whose JSON is in ``DIR/evals/`` is reused (those of a run trained further are redone). A
second call with the same arguments trains and evaluates nothing and rewrites the report.

Writes ``DIR/vmas_baselines.json`` (command, machine, versions, frames, every run's wall-clock and frames, every
evaluation, the aggregated table and the targets), ``DIR/vmas_baselines.md`` (the table, ready to paste into
benchmarks/README.md), ``DIR/curves_frames.png`` and ``DIR/curves_seconds.png`` (per task, one column: the
learning group's episode return and the task metric during training, mean ± std over seeds, from each run's
``history.jsonl``: ``episode/<group>_return`` and ``episode/<metric>`` of the collector batches, at the
training epsilon).

Tasks (``TASKS``): the learning group, its number of agents N, the task metrics, and what "return" means —
always the undiscounted episode sum of the env's reward per agent of the learning group, averaged over its
agents (``RewardSum``'s ``(group, "episode_reward")``):

- ``discovery`` (``env=vmas env.scenario=discovery``, 5 agents, 7 targets that do not respawn): group
  ``agent``; metric ``covered`` (fraction of the targets found in the episode); return: VMAS's covering reward
  minus collision penalties.
- ``simple_tag`` (``env=vmas env.scenario=simple_tag``, 3 adversaries, 1 good agent, 2 landmarks): only the
  adversaries learn; the good agent runs a fixed, deterministic flee-the-nearest-adversary policy
  (:class:`~torchrl_hgat.heuristics.FleeNearestAdversary`, the same for every method):
  ``training.fixed_groups=agent=flee_nearest_adversary``, so networks, losses and checkpoint entries exist for
  ``adversary`` only. (The committed runs of ``results/vmas_baselines/`` were trained before the option existed,
  as ``algo=METHOD_vs_flee``, the same training registered by this script then, which their summaries name; a
  checkpoint of such a run reads as the option's, :func:`torchrl_hgat.checkpoint.checkpoint_config`.)
  Metric ``catches`` (adversary–agent collisions per step); return: the adversary's (VMAS shares +10 per catch
  among the adversaries); the good agent's return is recorded beside it (``agent_return``).
- ``uav_recon`` (``env=uav_recon env.n_uavs=20``, paper Table 1): group ``uav``; metrics coverage, fairness,
  energy; return: eq. 7 per UAV.

Recipe of every run (as ``torchrl-hgat reproduce``): hidden 128, 32 worlds, 3,200 frames (at most ``--frames``)
and 32 updates per batch, epsilon 0.9 -> 0.3 over ``min(200K, F/2)`` frames (methods with an epsilon schedule),
fp32, one thread, seed = the run's seed; ``--set`` overrides any of it (an ``env.*`` item applies to the tasks
whose env has that field).

Evaluation: ``--episodes`` seeded episodes (seed 1000, the ``evaluate`` CLI's default, world seeds 1000 + chunk)
at ``--epsilon`` (default 0: Q-methods greedy, actor-critic methods sample pi) of each run's final checkpoint,
at its training N and at 2N (the transfer column). The task metrics are exactly those of
``torchrl-hgat evaluate --checkpoint CKPT --episodes E --epsilon EPS [env.N=...]``; the evaluation here also
reads each group's episode return (a transform that copies it into the metrics; it draws no random numbers).
A method whose network's input size is fixed by N (a centralised critic, QMIX's mixer, a padded observation)
cannot load at 2N: ``load_networks`` raises, and the reason is recorded as "cannot run".

Targets of the issue, computed and printed, not asserted: (1) an HGAT method has the best return on UAV recon;
(2) on discovery the best HGAT return is within the best baseline's 95% confidence interval or above it (t
interval over seeds; one seed: normal interval over episodes); (3) every HGAT method keeps >= 80% of its
per-agent return at 2x agents (return at 2N / return at N).
"""
from __future__ import annotations

import argparse
import json
import math
import os
import platform
import shlex
import subprocess
import sys
import time
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass, field
from pathlib import Path

import torch
from tensordict import TensorDictBase

ROOT = Path(__file__).resolve().parents[1]
if str(ROOT) not in sys.path:  # run as a script from anywhere
    sys.path.insert(0, str(ROOT))

from torchrl_hgat.algorithms import ALGORITHMS  # noqa: E402

METHODS = ("hgat_vb", "hgat_ac", "hgat_mappo", "mappo", "ippo", "iql", "qmix")
HGAT = ("hgat_vb", "hgat_ac", "hgat_mappo")
LABELS = {"hgat_vb": "HGAT-VB", "hgat_ac": "HGAT-AC", "hgat_mappo": "HGAT-MAPPO", "mappo": "MAPPO", "ippo": "IPPO",
          "iql": "IQL", "qmix": "QMIX"}
#: methods that are an algorithm with another model than its own (``algo=A model=M``); the others are ``algo=METHOD``
COMBINED = {"hgat_mappo": ("mappo", "hgat")}
EVAL_SEED = 1000  # the evaluate CLI's default


@dataclass(frozen=True)
class Task:
    """One benchmark task: its ``torchrl-hgat train`` env overrides, the learning group, the field holding its
    number of agents N, the task metrics (the first is the main one) and its ``training.fixed_groups``."""

    name: str
    env: tuple[str, ...]
    group: str
    n_field: str
    n: int
    metrics: tuple[str, ...]
    fixed_groups: str = ""


TASKS = {
    "discovery": Task("discovery", ("env=vmas", "env.scenario=discovery"), "agent", "n_agents", 5, ("covered",)),
    "simple_tag": Task("simple_tag", ("env=vmas", "env.scenario=simple_tag"), "adversary", "num_adversaries", 3,
                       ("catches",), fixed_groups="agent=flee_nearest_adversary"),
    "uav_recon": Task("uav_recon", ("env=uav_recon",), "uav", "n_uavs", 20, ("coverage", "fairness", "energy")),
}


# ------------------------------------------------------------------------------------------------ the runs
@dataclass
class Run:
    """One training run: ``name`` (its folder under ``DIR/runs``), the task, the method and the seed."""

    task: str
    method: str
    seed: int
    name: str = field(init=False)

    def __post_init__(self):
        self.name = f"{self.task}_{self.method}_s{self.seed}"

    @property
    def algo(self) -> str:
        return COMBINED.get(self.method, (self.method,))[0]

    @property
    def model(self) -> list[str]:
        """``["model=M"]`` for a combined method, else none (the algorithm's own network)."""
        return [f"model={COMBINED[self.method][1]}"] if self.method in COMBINED else []


def plan(tasks, methods, seeds: int) -> list[Run]:
    return [Run(t, m, s) for t in tasks for m in methods for s in range(seeds)]


def recipe(run: Run, frames: int, out: Path, dtype: str = "fp32", extra=()) -> list[str]:
    """The ``torchrl-hgat train`` overrides of ``run`` (the recipe, then ``extra``)."""
    from torchrl_hgat.config.env import ENVS

    task = TASKS[run.task]
    env_name = task.env[0].split("=", 1)[1]
    fields = ENVS[env_name].__dataclass_fields__
    extra = [o for o in extra if not o.startswith("env.") or o.split("=", 1)[0][4:] in fields]
    batch = min(3200, frames)
    algo_fields = ALGORITHMS[run.algo].config_class.__dataclass_fields__
    eps = [f"algo.eps_decay_frames={max(batch, min(200_000, frames // 2))}"] if "eps_decay_frames" in algo_fields else []
    fixed = [f"training.fixed_groups={task.fixed_groups}"] if task.fixed_groups else []
    return [*task.env, f"env.{task.n_field}={task.n}", f"algo={run.algo}", *run.model, "model.hidden=128", f"model.dtype={dtype}",
            *fixed, "env.num_envs=32", f"training.frames_per_batch={batch}", "training.updates_per_batch=32",
            f"training.warmup_frames={batch}", *eps, f"training.total_frames={frames}", f"training.seed={run.seed}",
            "training.threads=1", "training.progress=false", "training.eval_episodes=0", "training.checkpoint_every=10",
            "training.logger=none", *extra, f"training.out_dir={out / 'runs' / run.name}"]


def _read(path: Path) -> dict | None:
    try:
        return json.loads(path.read_text())
    except (OSError, ValueError):
        return None


def _launch(argv: list[str], log: Path) -> subprocess.CompletedProcess:
    """``argv`` in a subprocess with one thread, its output appended to ``log``; it imports the package from this
    tree, as this script does, and runs in the caller's working directory, where a relative ``--out`` means what
    it means here."""
    log.parent.mkdir(parents=True, exist_ok=True)
    env = {**os.environ, "OMP_NUM_THREADS": "1", "PYTHONPATH": os.pathsep.join([str(ROOT), os.environ.get("PYTHONPATH", "")])}
    with open(log, "a") as f:
        f.write(f"$ {shlex.join(argv)}\n")
        f.flush()
        return subprocess.run(argv, stdout=f, stderr=subprocess.STDOUT, env=env)


def finished(run: Run, frames: int, out: Path) -> bool:
    s = _read(out / "runs" / run.name / "summary.json")
    return s is not None and s["counters"]["frames"] >= frames and not s.get("interrupted")


def train_runs(runs: list[Run], frames: int, out: Path, workers: int, dtype: str = "fp32", extra=()) -> list[str]:
    """Train the unfinished runs, ``workers`` at a time; returns the names of those trained (further) now; a
    failed run is reported and left out."""
    pending = [r for r in runs if not finished(r, frames, out)]
    print(f"training {len(pending)} of {len(runs)} runs ({frames:,} frames each, {max(1, workers)} at a time, "
          f"{len(runs) - len(pending)} already done)", flush=True)
    done: list[str] = []

    def one(i_run):
        i, run = i_run
        folder = out / "runs" / run.name
        overrides = recipe(run, frames, out, dtype, extra)
        if (folder / "checkpoint.pt").exists():  # interrupted, or trained to fewer frames: continue it
            overrides = [f"training.resume={folder / 'checkpoint.pt'}", f"training.total_frames={frames}"]
        print(f"  [{i}/{len(pending)}] start {run.name}", flush=True)
        start = time.time()
        proc = _launch([sys.executable, "-m", "torchrl_hgat", "train", *overrides], folder / "train.log")
        if proc.returncode != 0:
            print(f"  [{i}/{len(pending)}] FAILED {run.name} (exit {proc.returncode}); see {folder / 'train.log'}",
                  flush=True)
            return
        c = (_read(folder / "summary.json") or {}).get("counters", {})
        print(f"  [{i}/{len(pending)}] trained {run.name} in {time.time() - start:.0f} s ({c.get('frames', 0):,} frames, "
              f"{c.get('frames', 0) / max(c.get('train_seconds', 0.0), 1e-9):.0f} frames/s)", flush=True)
        done.append(run.name)

    with ThreadPoolExecutor(max(1, workers)) as pool:
        list(pool.map(one, enumerate(pending, 1)))
    return done


# ----------------------------------------------------------------------------------------------- evaluation
def _return_metrics(groups):
    """A transform copying each group's episode return (mean over its agents of ``(g, "episode_reward")``) into
    ``("metrics", "<g>_return")``, so that :func:`torchrl_hgat.evaluation.evaluate` reports it."""
    from torchrl.data import Unbounded
    from torchrl.envs import Transform

    class EpisodeReturnMetrics(Transform):
        def __init__(self):
            super().__init__(in_keys=[], out_keys=[])

        def _write(self, src: TensorDictBase, dst: TensorDictBase, zero: bool) -> TensorDictBase:
            metrics = dst.get("metrics")
            for g in groups:
                ret = src.get((g, "episode_reward"), None)
                value = torch.zeros(*dst.batch_size, 1, device=dst.device) if ret is None or zero else ret.mean(-2)
                metrics.set(f"{g}_return", value)
            return dst

        def _step(self, tensordict, next_tensordict):
            return self._write(next_tensordict, next_tensordict, False)

        def _reset(self, tensordict, tensordict_reset):
            return self._write(tensordict_reset, tensordict_reset, True)

        def transform_observation_spec(self, spec):
            for g in groups:
                spec["metrics", f"{g}_return"] = Unbounded(shape=(*spec.shape, 1), device=spec.device)
            return spec

    return EpisodeReturnMetrics()


def evaluate_checkpoint(checkpoint: Path, episodes: int, epsilon: float, overrides=(), seed: int = EVAL_SEED) -> dict:
    """``{"metrics": {name: {"mean", "std", "n"}}, ...}`` of ``episodes`` seeded episodes of ``checkpoint`` (the
    env metrics exactly as the ``evaluate`` CLI computes them, plus ``<group>_return`` of every group), or
    ``{"cannot_run": reason}`` where the networks do not load into the env of ``overrides``."""
    from torchrl_hgat.algorithms import get_algorithm
    from torchrl_hgat.bookkeeping import quiet_torchrl
    from torchrl_hgat.checkpoint import checkpoint_config, load_checkpoint, load_networks
    from torchrl_hgat.config import parse_overrides
    from torchrl_hgat.evaluation import evaluate

    state = load_checkpoint(checkpoint)
    cfg = parse_overrides(list(overrides), base=checkpoint_config(state))
    algorithm = get_algorithm(cfg)
    base = cfg.env.make(num_envs=1)
    try:
        nets = load_networks(state, base)
    except ValueError as err:
        return {"cannot_run": str(err)}
    for net in nets.values():
        net.eval()
    groups = list(base.group_map)

    def make(n, c):
        env = algorithm.make_env(nets, num_envs=n, seed=seed + c)
        env.append_transform(_return_metrics(groups))
        return env

    start = time.time()
    with quiet_torchrl():
        metrics = evaluate(make, lambda env: algorithm.with_fixed(algorithm.policy(nets, epsilon)), episodes, seed=seed)
    return {"metrics": metrics, "seconds": time.time() - start}


def eval_cases(run: Run, out: Path) -> list[tuple[int, Path]]:
    n = TASKS[run.task].n
    return [(k, out / "evals" / f"{run.name}_at{k}.json") for k in (n, 2 * n)]


def run_evaluations(runs: list[Run], episodes: int, epsilon: float, out: Path, workers: int) -> None:
    """Evaluate every finished run at N and 2N (subprocesses of this file, ``workers`` at a time)."""
    jobs = [(run, k, path) for run in runs if (out / "runs" / run.name / "summary.json").exists()
            for k, path in eval_cases(run, out) if not path.exists()]
    print(f"evaluating {len(jobs)} (run, N) cases ({episodes} episodes each, epsilon {epsilon:g})", flush=True)

    def one(i_job):
        i, (run, k, path) = i_job
        field_ = TASKS[run.task].n_field
        proc = _launch([sys.executable, str(Path(__file__).resolve()), "_evaluate", str(out / "runs" / run.name /
                        "checkpoint.pt"), str(path), str(episodes), str(epsilon), f"env.{field_}={k}"],
                       out / "evals" / "evaluate.log")
        result = _read(path)
        if proc.returncode != 0 or result is None:
            print(f"  [{i}/{len(jobs)}] FAILED {run.name} at N={k}; see {out / 'evals' / 'evaluate.log'}", flush=True)
        elif "cannot_run" in result:
            print(f"  [{i}/{len(jobs)}] {run.name} at N={k}: cannot run ({result['cannot_run'][:90]}...)", flush=True)
        else:
            g = TASKS[run.task].group
            print(f"  [{i}/{len(jobs)}] {run.name} at N={k}: return {result['metrics'][f'{g}_return']['mean']:.3f} "
                  f"({result['seconds']:.0f} s)", flush=True)

    with ThreadPoolExecutor(max(1, workers)) as pool:
        list(pool.map(one, enumerate(jobs, 1)))


# ------------------------------------------------------------------------------------- aggregation, targets
T975 = {1: 12.706, 2: 4.303, 3: 3.182, 4: 2.776, 5: 2.571, 6: 2.447, 7: 2.365, 8: 2.306, 9: 2.262, 10: 2.228,
        15: 2.131, 20: 2.086, 30: 2.042}


def t975(df: int) -> float:
    """Two-sided 95% Student-t quantile for ``df`` degrees of freedom (1.96 beyond 30)."""
    if df in T975:
        return T975[df]
    below = [k for k in T975 if k <= df]
    return T975[max(below)] if df <= 30 else 1.96


def summarize(per_seed: list[dict]) -> dict:
    """Seed results ``[{"mean", "std", "n"}]`` (one evaluation each) -> ``{"mean", "std", "ci95", "seeds",
    "episodes"}``: mean and sample std over the seeds' means, and the half-width of the 95% interval of the mean
    (t over seeds; one seed: 1.96 std / sqrt(episodes) over its episodes)."""
    means = [r["mean"] for r in per_seed]
    s = len(means)
    mu = sum(means) / s
    if s > 1:
        sd = math.sqrt(sum((x - mu) ** 2 for x in means) / (s - 1))
        ci = t975(s - 1) * sd / math.sqrt(s)
    else:
        sd = per_seed[0]["std"]
        ci = 1.96 * sd / math.sqrt(max(per_seed[0]["n"], 1))
    return {"mean": mu, "std": sd, "ci95": ci, "seeds": s, "episodes": per_seed[0]["n"]}


def aggregate(evals: dict) -> dict:
    """``evals``: ``{(task, method, seed, N): evaluation JSON}`` -> ``{task: {method: {"at_n": {metric: stats},
    "at_2n": {metric: stats} | None, "cannot_run": reason | None, "seeds": [..]}}}`` (stats: :func:`summarize`;
    metrics: the task's, ``return`` = the learning group's, and the other groups' ``<g>_return``)."""
    table: dict = {}
    for task_name, task in TASKS.items():
        for method in METHODS:
            entry = {"at_n": None, "at_2n": None, "cannot_run": None, "seeds": []}
            for label, k in (("at_n", task.n), ("at_2n", 2 * task.n)):
                results = [v for (t, m, _s, n), v in sorted(evals.items()) if (t, m, n) == (task_name, method, k)]
                blocked = [r["cannot_run"] for r in results if "cannot_run" in r]
                if blocked:
                    entry["cannot_run"] = blocked[0]
                ok = [r["metrics"] for r in results if "metrics" in r]
                if ok:
                    names = {"return" if key == f"{task.group}_return" else key for key in ok[0]}
                    entry[label] = {name: summarize([r[f"{task.group}_return" if name == "return" else name] for r in ok])
                                    for name in sorted(names)}
                if label == "at_n":
                    entry["seeds"] = sorted(s for (t, m, s, n) in evals if (t, m, n) == (task_name, method, k))
            if entry["at_n"] is not None or entry["cannot_run"] is not None:
                table.setdefault(task_name, {})[method] = entry
    return table


def _ret(table, task, method, where="at_n"):
    e = table.get(task, {}).get(method, {}).get(where)
    return None if e is None else e["return"]


def targets(table: dict) -> dict:
    """The issue's three targets (module docstring), each ``{"met": bool | None, "detail": str, ...}``; None:
    not enough results to decide."""
    out = {}
    # 1. HGAT the best on UAV recon (by return; the main metric beside it)
    uav = {m: _ret(table, "uav_recon", m) for m in METHODS if _ret(table, "uav_recon", m) is not None}
    if uav and any(m in uav for m in HGAT) and any(m not in HGAT for m in uav):
        best = max(uav, key=lambda m: uav[m]["mean"])
        by_metric = {m: table["uav_recon"][m]["at_n"]["coverage"]["mean"] for m in uav}
        best_cov = max(by_metric, key=by_metric.get)
        out["uav_recon_hgat_best"] = {"met": best in HGAT, "best_by_return": best, "best_by_coverage": best_cov,
                                      "detail": f"best return: {LABELS[best]} ({uav[best]['mean']:.3f}); best coverage: "
                                                f"{LABELS[best_cov]} ({by_metric[best_cov]:.3f})"}
    else:
        out["uav_recon_hgat_best"] = {"met": None, "detail": "needs an HGAT method and a baseline on uav_recon"}
    # 2. discovery: best HGAT within the best baseline's 95% CI or better
    disc = {m: _ret(table, "discovery", m) for m in METHODS if _ret(table, "discovery", m) is not None}
    hg = [m for m in HGAT if m in disc]
    bl = [m for m in disc if m not in HGAT]
    if hg and bl:
        h = max(hg, key=lambda m: disc[m]["mean"])
        b = max(bl, key=lambda m: disc[m]["mean"])
        low = disc[b]["mean"] - disc[b]["ci95"]
        out["discovery_within_ci"] = {"met": disc[h]["mean"] >= low, "hgat": h, "baseline": b,
                                      "hgat_return": disc[h]["mean"], "baseline_ci95": [low, disc[b]["mean"] + disc[b]["ci95"]],
                                      "detail": f"{LABELS[h]} {disc[h]['mean']:.3f} against {LABELS[b]}'s 95% CI "
                                                f"[{low:.3f}, {disc[b]['mean'] + disc[b]['ci95']:.3f}]"}
    else:
        out["discovery_within_ci"] = {"met": None, "detail": "needs an HGAT method and a baseline on discovery"}
    # 3. HGAT transfer at 2x agents keeps >= 80% of its per-agent return
    ratios = {}
    for task in TASKS:
        for m in HGAT:
            a, b = _ret(table, task, m), _ret(table, task, m, "at_2n")
            if a is None or b is None:
                continue
            ratio = b["mean"] / a["mean"] if a["mean"] > 0 else None
            ratios[f"{task}|{m}"] = {"at_n": a["mean"], "at_2n": b["mean"], "ratio": ratio,
                                     "met": None if ratio is None else ratio >= 0.8}
    decided = [r["met"] for r in ratios.values() if r["met"] is not None]
    out["hgat_transfer_80"] = {"met": all(decided) if decided else None, "cases": ratios,
                               "detail": "; ".join(f"{k.replace('|', ' ')}: " + ("ratio undefined (return at N <= 0)"
                                                   if r["ratio"] is None else f"{r['ratio']:.2f}")
                                                   for k, r in ratios.items()) or "no HGAT transfer results"}
    return out


# ------------------------------------------------------------------------------------------ curves, report
def curves(runs: list[Run], out: Path, x: str) -> Path:
    """Per task (columns): the learning group's episode return and the main metric (rows) against ``x``
    (``frames`` or ``seconds``), mean ± std over seeds of the training batches (``history.jsonl``)."""
    import numpy as np
    from matplotlib.figure import Figure
    from matplotlib.ticker import FuncFormatter

    from torchrl_hgat.plots import read_history, save_figure

    tasks = [t for t in TASKS if any(r.task == t for r in runs)]
    fig = Figure(figsize=(4.6 * max(1, len(tasks)), 6.4))
    axes = fig.subplots(2, max(1, len(tasks)), squeeze=False)
    for col, task_name in enumerate(tasks):
        task = TASKS[task_name]
        keys = (f"episode/{task.group}_return", f"episode/{task.metrics[0]}")
        for method in METHODS:
            hists = [read_history(p) for r in runs if (r.task, r.method) == (task_name, method)
                     and (p := out / "runs" / r.name / "history.jsonl").exists()]
            for row, key in enumerate(keys):
                series = [(np.array([h[x] for h in rows if key in h]), np.array([h[key] for h in rows if key in h]))
                          for rows in hists]
                series = [(xs, ys) for xs, ys in series if len(xs)]
                if not series:
                    continue
                lo, hi = max(xs[0] for xs, _ in series), min(xs[-1] for xs, _ in series)
                grid = np.linspace(lo, hi, 100) if hi > lo else np.array([hi])
                ys = np.stack([np.interp(grid, xs, v) for xs, v in series])
                mu, sd = ys.mean(0), ys.std(0)
                ax = axes[row][col]
                ax.plot(grid, mu, label=f"{LABELS[method]} ({len(series)})", marker="o" if len(grid) == 1 else None)
                ax.fill_between(grid, mu - sd, mu + sd, alpha=0.2)
        for row, key in enumerate(keys):
            ax = axes[row][col]
            ax.set_title(f"{task_name}: {key.split('/')[-1]}")
            ax.set_xlabel("frames" if x == "frames" else "wall-clock training time (s)")
            if x == "frames":
                ax.xaxis.set_major_formatter(FuncFormatter(lambda v, _: f"{v / 1000:.0f}K"))
            ax.grid(alpha=0.3)
        axes[0][col].legend(fontsize=7)
    fig.suptitle("Training batches (training epsilon), mean ± std over seeds (seeds in brackets)")
    fig.tight_layout()
    return save_figure(fig, out / f"curves_{x}.png")


def _fmt(e, metric="return"):
    if e is None:
        return "–"
    s = e[metric]
    return f"{s['mean']:.3f} ± {s['std']:.3f}"


def _short(reason: str) -> str:
    """The shape clause of a ``load_networks`` refusal (the whole reason where it has none)."""
    if "the value of shape" in reason:
        return "the value of shape" + reason.split("the value of shape", 1)[1].split(". ", 1)[0]
    return reason


def markdown(table: dict, goals: dict, meta: dict, seconds: dict | None = None) -> str:
    """The report: one table per task (return, task metrics, return at 2N, transfer ratio, mean training
    seconds per run from ``seconds`` ``{(task, method): s}``), then the targets."""
    seconds = seconds or {}
    lines = [f"VMAS discovery, VMAS simple_tag (adversaries learn, the good agent flees) and UAV recon (N = 20): "
             f"{meta['frames']:,} frames per run, seeds {meta['seeds']}, {meta['episodes']} seeded evaluation episodes "
             f"at epsilon {meta['epsilon']:g}; mean ± std over seeds of each run's mean (one seed: ± std over "
             f"episodes). Return: undiscounted episode return per agent of the learning group. Transfer: the same "
             f"checkpoint at 2x the agents (discovery 10, simple_tag 6 adversaries, UAV recon 40). Command: "
             f"`{meta['command']}`; {meta['machine']['cores']} cores ({meta['machine']['cpu']}); "
             f"{meta['wall_clock_hours']:.2f} h of training in all.", ""]
    for task_name, task in TASKS.items():
        rows = table.get(task_name)
        if not rows:
            continue
        n = task.n
        metric_cols = list(task.metrics)
        lines += [f"**{task_name}** (N = {n}, group `{task.group}`)", "",
                  "| method | return | " + " | ".join(metric_cols) + f" | return at 2N = {2 * n} | transfer ratio | "
                  f"{metric_cols[0]} at 2N | train s / run |", "|---" * (6 + len(metric_cols)) + "|"]
        for method, e in rows.items():
            if e["at_2n"] is not None:
                t, t_metric = _fmt(e["at_2n"]), _fmt(e["at_2n"], metric_cols[0])
                a, b = e["at_n"]["return"]["mean"] if e["at_n"] else None, e["at_2n"]["return"]["mean"]
                ratio = f"{b / a:.2f}" if a and a > 0 else "–"
            else:
                t, ratio = ("cannot run" if e["cannot_run"] else "–"), "–"
                t_metric = t
            lines.append(f"| {LABELS[method]} | {_fmt(e['at_n'])} | "
                         + " | ".join(_fmt(e["at_n"], m) for m in metric_cols) + f" | {t} | {ratio} | {t_metric} | "
                         + (f"{seconds[(task_name, method)]:.0f}" if (task_name, method) in seconds else "–") + " |")
        blocked = [LABELS[m] for m, e in rows.items() if e["cannot_run"]]
        if blocked:
            first = next(e["cannot_run"] for e in rows.values() if e["cannot_run"])
            lines += ["", f"Cannot run at 2N ({', '.join(blocked)}): `load_networks` refuses, the input size is fixed by "
                          f"the training N (e.g. \"{_short(first)}\"; every reason in the JSON)."]
        lines.append("")
    lines += ["Targets (computed, not asserted):", ""]
    names = {"uav_recon_hgat_best": "HGAT the best on UAV recon (return)",
             "discovery_within_ci": "discovery: best HGAT within the best baseline's 95% CI or better",
             "hgat_transfer_80": "HGAT keeps >= 80% of its per-agent return at 2x agents"}
    for key, label in names.items():
        g = goals[key]
        status = {True: "met", False: "**not met**", None: "undecided"}[g["met"]]
        lines.append(f"- {label}: {status} ({g['detail']})")
    return "\n".join(lines) + "\n"


def machine() -> dict:
    cpu = platform.processor() or platform.machine()
    try:
        cpu = next(line.split(":", 1)[1].strip() for line in open("/proc/cpuinfo") if line.startswith("model name"))
    except (OSError, StopIteration):
        pass
    return {"cores": os.cpu_count(), "cpu": cpu, "load_average": os.getloadavg() if hasattr(os, "getloadavg") else None}


def report(runs: list[Run], args, out: Path) -> dict:
    from torchrl_hgat.bookkeeping import versions

    evals = {}
    for run in runs:
        for k, path in eval_cases(run, out):
            data = _read(path)
            if data is not None:
                evals[(run.task, run.method, run.seed, k)] = data
    table = aggregate(evals)
    goals = targets(table)
    per_run = {}
    for run in runs:
        s = _read(out / "runs" / run.name / "summary.json")
        if s is not None:
            per_run[run.name] = {"task": run.task, "method": run.method, "seed": run.seed, "algo": run.algo,
                                 "frames": s["counters"]["frames"], "updates": s["counters"]["updates"],
                                 "train_seconds": s["counters"]["train_seconds"],
                                 "command": "torchrl-hgat train " + " ".join(recipe(run, args.frames, out, args.dtype,
                                                                                     args.set or ()))}
    meta = {"command": args.command, "frames": args.frames, "seeds": args.seeds, "episodes": args.episodes,
            "epsilon": args.epsilon, "machine": machine(), "versions": versions(),
            "wall_clock_hours": sum(r["train_seconds"] for r in per_run.values()) / 3600}
    by_method: dict = {}
    for r in per_run.values():
        by_method.setdefault((r["task"], r["method"]), []).append(r["train_seconds"])
    md = markdown(table, goals, meta, {k: sum(v) / len(v) for k, v in by_method.items()})
    (out / "vmas_baselines.md").write_text(md)
    result = {**meta, "tasks": {k: vars(v) for k, v in TASKS.items()}, "runs": per_run, "table": table,
              "targets": goals, "evaluations": {"|".join(map(str, k)): v for k, v in evals.items()}}
    (out / "vmas_baselines.json").write_text(json.dumps(result, indent=2, default=list))
    for x in ("frames", "seconds"):
        curves(runs, out, x)
    print(md)
    return result


def main(argv=None) -> int:
    argv = sys.argv[1:] if argv is None else argv
    if argv[:1] == ["_evaluate"]:  # CHECKPOINT OUT EPISODES EPSILON [env.k=v ...]
        torch.set_num_threads(1)
        ckpt, dest, episodes, eps, *overrides = argv[1:]
        result = evaluate_checkpoint(Path(ckpt), int(episodes), float(eps), overrides)
        result.update(checkpoint=ckpt, episodes=int(episodes), epsilon=float(eps), seed=EVAL_SEED, overrides=overrides)
        Path(dest).parent.mkdir(parents=True, exist_ok=True)
        Path(dest).write_text(json.dumps(result, indent=2))
        return 0
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0],
                                formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--frames", type=int, required=True, help="frames per run (rounded up to whole batches)")
    p.add_argument("--seeds", type=int, default=3, help="seeds 0..S-1 of every (task, method)")
    p.add_argument("--episodes", type=int, default=64, help="evaluation episodes per (run, N)")
    p.add_argument("--epsilon", type=float, default=0.0, help="exploration epsilon at evaluation")
    p.add_argument("--out", default="runs/vmas_baselines", help="folder of the runs, evaluations and report (reused)")
    p.add_argument("--workers", type=int, default=2, help="runs (and evaluations) at once, one thread each")
    p.add_argument("--tasks", nargs="+", default=list(TASKS), choices=list(TASKS))
    p.add_argument("--methods", nargs="+", default=list(METHODS), choices=list(METHODS))
    p.add_argument("--dtype", default="fp32", choices=("fp32", "bf16", "auto"), help="model.dtype of every run")
    p.add_argument("--set", nargs="*", help="train overrides for every run, e.g. model.hidden=64")
    args = p.parse_args(argv)
    for name in ("frames", "seeds", "episodes"):
        if getattr(args, name) < 1:
            p.error(f"--{name} must be >= 1")
    args.command = "python benchmarks/vmas_baselines.py " + shlex.join(argv)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    runs = plan(args.tasks, args.methods, args.seeds)
    trained = train_runs(runs, args.frames, out, args.workers, args.dtype, args.set or ())
    for name in trained:  # trained (further) now: its evaluations are stale
        for stale in (out / "evals").glob(f"{name}_at*.json"):
            stale.unlink()
    run_evaluations(runs, args.episodes, args.epsilon, out, args.workers)
    report(runs, args, out)
    print(f"wrote {out / 'vmas_baselines.md'}, {out / 'vmas_baselines.json'}, {out / 'curves_frames.png'}, "
          f"{out / 'curves_seconds.png'}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
