"""HGAT-VB, HGAT-AC and HGAT-MAPPO (``algo=mappo model=hgat``) against TorchRL's multi-agent baselines (MAPPO, IPPO,
IQL, QMIX) on VMAS discovery, VMAS simple_tag and UAV recon (N = 20), at equal frame budgets.

    python -m benchmarks.vmas_baselines --frames F [--seconds T] [--seeds 3] [--episodes 64] [--out DIR]
        [--workers 2] [--tasks discovery simple_tag uav_recon] [--methods hgat_vb ... qmix] [--epsilon 0]
        [--set key=value ...]

A plan on :mod:`torchrl_hgat.experiments`, resumable over several sittings: every (task, method, seed) is an
experiments ``Run`` (:func:`plan`) trained by its launcher with the CLI (``torchrl-hgat train``) into
``DIR/runs/TASK_METHOD_sSEED``, ``--workers`` runs at a time (subprocesses, one torch thread each; 0: one after
the other in this process); a run whose ``summary.json`` says it reached ``--frames`` (or spent ``--seconds``) is
skipped, an interrupted or shorter one resumes from its checkpoint and keeps the epsilon schedule of its first
sitting (``KEEP``; any other setting that differs from the folder's run is refused up front). The evaluations
are cases of its grid (:func:`eval_cases`, ``DIR/evals/TASK_METHOD_sSEED_atN.json``, evaluated by
:func:`evaluate_checkpoint` in ``--workers`` subprocesses of this file); each whose JSON exists is reused (those
of a run trained further are redone). A second call with the same arguments trains and evaluates nothing and
rewrites the report. A run or evaluation that fails is listed in the report, the others go on, and the script
exits 1.

``--seconds T`` gives every run a budget of ``T`` training seconds as well (``training.time_limit_minutes = T/60``:
collection and updates count, evaluation and checkpoint writing do not): a run stops at ``F`` frames or ``T``
seconds, whichever comes first, and one that spent its seconds counts as finished (a larger ``--seconds`` later
continues it); the report's first line gives the budget in seconds and the JSON holds ``"seconds"``.

Writes ``DIR/vmas_baselines.json`` (command, machine, versions, frames, every run's wall-clock and frames, every
evaluation, the aggregated table and the targets), ``DIR/vmas_baselines.md`` (the table, ready to paste into
a results page), ``DIR/curves_frames.png`` and ``DIR/curves_seconds.png`` (per task, one column: the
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

Recipe of every run (as ``torchrl-hgat reproduce``, :func:`recipe`): hidden 128, 32 worlds, 3,200 frames (at most
``--frames``) and 32 updates per batch, epsilon 0.9 -> 0.3 over ``min(200K, F/2)`` frames (methods with an epsilon
schedule), fp32, one thread, seed = the run's seed; ``--set`` overrides any of it (an ``env.*`` item applies to the
tasks whose env has that field) but what the launcher sets (the seed, the folder, one thread).

Evaluation: ``--episodes`` seeded episodes (seed 1000, the ``evaluate`` CLI's default, world seeds 1000 + chunk)
at ``--epsilon`` (default 0: Q-methods greedy, actor-critic methods sample pi) of each run's final checkpoint,
at its training N and at 2N (the transfer column). The task metrics are exactly those of
``torchrl-hgat evaluate --checkpoint CKPT --episodes E --epsilon EPS [env.N=...]``; the evaluation here also
reads each group's episode return (a transform that copies it into the metrics; it draws no random numbers).
A method whose network's input size is fixed by N (a centralised critic, QMIX's mixer, a padded observation)
cannot load at 2N: ``load_networks`` raises, and the reason is recorded as "cannot run".
Beside the methods, a ``random`` row: ``torchrl-hgat evaluate --baseline random`` (every learning agent draws a
uniform action at every step; simple_tag's good agent flees as in training) in the same seeded episodes at N and
2N (:func:`evaluate_random`, ``DIR/evals/TASK_random_atN.json``, reused when it exists).

Targets, computed and printed, not asserted: (1) an HGAT method has the best return on UAV recon;
(2) on discovery the best HGAT return is within the best baseline's 95% confidence interval or above it (t
interval over seeds; one seed: normal interval over episodes); (3) every HGAT method keeps >= 80% of its
per-agent return at 2x agents (return at 2N / return at N).
"""
from __future__ import annotations

import argparse
import json
import math
import sys
import time
from dataclasses import dataclass
from pathlib import Path

import torch
from tensordict import TensorDictBase

from benchmarks.common import command, machine, write_json
from torchrl_hgat.algorithms import ALGORITHMS
from torchrl_hgat.config import parse_overrides
from torchrl_hgat.experiments import Case, Run, evaluate_cases, train_runs
from torchrl_hgat.experiments.launch import read_json
from torchrl_hgat.experiments.plan import RESERVED, check_reserved, override_key, time_limit

METHODS = ("hgat_vb", "hgat_ac", "hgat_mappo", "mappo", "ippo", "iql", "qmix")
HGAT = ("hgat_vb", "hgat_ac", "hgat_mappo")
LABELS = {"hgat_vb": "HGAT-VB", "hgat_ac": "HGAT-AC", "hgat_mappo": "HGAT-MAPPO", "mappo": "MAPPO", "ippo": "IPPO",
          "iql": "IQL", "qmix": "QMIX",
          "random": "random"}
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
#: fields a run trained in an earlier sitting keeps from it: its epsilon schedule (``min(200K, F/2)`` of its first)
KEEP = ("algo.eps_decay_frames",)


def algo_of(method: str) -> str:
    """The ``algo=`` of ``method``."""
    return COMBINED.get(method, (method,))[0]


@dataclass(frozen=True)
class TaskRun(Run):
    """A run of the benchmark: an experiments :class:`~torchrl_hgat.experiments.plan.Run` (its folder
    ``DIR/runs/TASK_METHOD_sSEED``) with its task and method."""

    task: str
    method: str

    @property
    def algo(self) -> str:
        return algo_of(self.method)


def env_items(task_name: str, extra) -> list[str]:
    """The ``env.*`` items of ``extra`` whose field the env of ``task_name`` has."""
    from torchrl_hgat.config.env import ENVS

    fields = ENVS[TASKS[task_name].env[0].split("=", 1)[1]].__dataclass_fields__
    return [o for o in extra if o.startswith("env.") and o.split("=", 1)[0][4:] in fields]


def training_settings(algo: str) -> tuple[str, ...]:
    """Every method's training settings in the comparison: lr 1e-3, 32 updates per batch, and HGAT-VB's target
    copy every 5 updates (the other methods keep their own intervals, or have no target)."""
    return ("training.lr=1e-3", "training.updates_per_batch=32", *(["algo.target_update_interval=5"]
                                                                   if algo == "hgat_vb" else []))


def recipe(task_name: str, method: str, seed: int, frames: int, dtype: str = "fp32", extra=(),
           seconds: float | None = None) -> list[str]:
    """The ``torchrl-hgat train`` overrides of a run but its ``training.out_dir`` (the recipe, a
    ``training.time_limit_minutes`` of ``seconds``, then ``extra``; an ``env.*`` item of ``extra`` applies to the
    tasks whose env has that field); a bad ``seconds`` raises :class:`~torchrl_hgat.config.ConfigError`."""
    task = TASKS[task_name]
    applying = env_items(task_name, extra)
    extra = [o for o in extra if not o.startswith("env.") or o in applying]
    batch = min(3200, frames)
    algo_fields = ALGORITHMS[algo_of(method)].config_class.__dataclass_fields__
    eps = [f"algo.eps_decay_frames={max(batch, min(200_000, frames // 2))}"] if "eps_decay_frames" in algo_fields else []
    model = [f"model={COMBINED[method][1]}"] if method in COMBINED else []
    fixed = [f"training.fixed_groups={task.fixed_groups}"] if task.fixed_groups else []
    limit = time_limit(seconds, extra)
    return [*task.env, f"env.{task.n_field}={task.n}", f"algo={algo_of(method)}", *model, "model.hidden=128",
            f"model.dtype={dtype}", "model.frame=absolute", *fixed, "env.num_envs=32", f"training.frames_per_batch={batch}",
            *training_settings(algo_of(method)), f"training.warmup_frames={batch}", *eps,
            f"training.total_frames={frames}",
            *limit, f"training.seed={seed}", "training.threads=1", "training.progress=false",
            "training.eval_episodes=0", "training.checkpoint_every=10", "training.logger=none", *extra]


def plan(tasks, methods, seeds: int, frames: int, dtype: str = "fp32", extra=(), seconds: float | None = None
         ) -> list[TaskRun]:
    """Every (task, method, seed) run, its overrides the :func:`recipe`'s but what the launcher sets."""
    return [TaskRun(f"{t}_{m}_s{s}", f"{t}_{m}", tuple(o for o in recipe(t, m, s, frames, dtype, extra, seconds)
                                                      if override_key(o) not in RESERVED), s, t, m)
            for t in tasks for m in methods for s in range(seeds)]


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


def evaluate_checkpoint(checkpoint: Path, episodes: int, epsilon: float, seed: int = EVAL_SEED,
                        env_overrides=()) -> dict:
    """``{"metrics": {name: {"mean", "std", "n"}}, "seconds", "checkpoint", "episodes", "epsilon", "seed",
    "overrides"}`` of ``episodes`` seeded episodes of ``checkpoint`` (the env metrics exactly as the ``evaluate``
    CLI computes them, plus ``<group>_return`` of every group), or ``{"cannot_run": reason, ...}`` where the
    networks do not load into the env of ``env_overrides``."""
    from torchrl_hgat.algorithms import get_algorithm
    from torchrl_hgat.bookkeeping import quiet_torchrl
    from torchrl_hgat.checkpoint import checkpoint_config, load_checkpoint, load_networks
    from torchrl_hgat.config import parse_overrides
    from torchrl_hgat.evaluation import evaluate

    about = {"checkpoint": str(checkpoint), "episodes": episodes, "epsilon": epsilon, "seed": seed,
             "overrides": list(env_overrides)}
    state = load_checkpoint(checkpoint)
    cfg = parse_overrides(list(env_overrides), base=checkpoint_config(state))
    algorithm = get_algorithm(cfg)
    base = cfg.env.make(num_envs=1)
    try:
        nets = load_networks(state, base)
    except ValueError as err:
        return {"cannot_run": str(err), **about}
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
    return {"metrics": metrics, "seconds": time.time() - start, **about}


def random_overrides(task_name: str, n: int, extra=()) -> list[str]:
    """The ``torchrl-hgat evaluate --baseline random`` overrides of ``task_name`` at ``n`` agents: its env with
    ``extra``'s ``env.*`` items that apply (:func:`env_items`, as :func:`recipe`) and its fixed groups."""
    task = TASKS[task_name]
    fixed = [f"training.fixed_groups={task.fixed_groups}"] if task.fixed_groups else []
    env = [o for o in env_items(task_name, extra) if override_key(o) not in (f"env.{task.n_field}", "env.num_envs")]
    return [*task.env, f"env.{task.n_field}={n}", *env, *fixed]


def evaluate_random(task_name: str, n: int, episodes: int, seed: int = EVAL_SEED, extra=()) -> dict:
    """``{"metrics", "seconds", "baseline": "random", "episodes", "seed", "overrides"}`` of ``episodes`` seeded
    episodes of the random baseline (``torchrl-hgat evaluate --baseline random`` with :func:`random_overrides`;
    its env metrics exactly, plus ``<group>_return`` of every group)."""
    from torchrl_hgat.bookkeeping import quiet_torchrl
    from torchrl_hgat.environment import make_env
    from torchrl_hgat.evaluation import evaluate
    from torchrl_hgat.heuristics import baseline_policy

    overrides = random_overrides(task_name, n, extra)
    cfg = parse_overrides(overrides)
    groups = list(cfg.env.make(num_envs=1).group_map)

    def make(k, c):
        env = make_env(cfg.env, num_envs=k, seed=seed + c)
        env.append_transform(_return_metrics(groups))
        return env

    start = time.time()
    with quiet_torchrl():
        metrics = evaluate(make, lambda env: baseline_policy("random", env, cfg), episodes, seed=seed)
    return {"metrics": metrics, "seconds": time.time() - start, "baseline": "random", "episodes": episodes,
            "seed": seed, "overrides": overrides}


def random_path(task_name: str, out: Path, k: int) -> Path:
    return out / "evals" / f"{task_name}_random_at{k}.json"


def run_random(tasks, episodes: int, out: Path, extra=()) -> None:
    """The random baseline's evaluations at N and 2N of every task (in this process; those on disk with the same
    episodes and overrides are kept)."""
    for name in tasks:
        for k in (TASKS[name].n, 2 * TASKS[name].n):
            path = random_path(name, out, k)
            old = read_json(path)
            if old is not None and old["episodes"] == episodes and old["overrides"] == random_overrides(name, k, extra):
                continue
            print(f"random baseline: {name} at N = {k}", flush=True)
            path.parent.mkdir(parents=True, exist_ok=True)
            path.write_text(json.dumps(evaluate_random(name, k, episodes, extra=extra), indent=2))


def eval_path(run: TaskRun, out: Path, k: int) -> Path:
    return out / "evals" / f"{run.name}_at{k}.json"


def eval_cases(run: TaskRun, out: Path, epsilon: float) -> list[Case]:
    """``run``'s evaluations: at its task's N and at 2N, at ``epsilon``."""
    task = TASKS[run.task]
    return [Case(run.folder(out) / "checkpoint.pt", epsilon, eval_path(run, out, k), (f"env.{task.n_field}={k}",))
            for k in (task.n, 2 * task.n)]


def run_evaluations(runs: list[TaskRun], episodes: int, epsilon: float, out: Path, workers: int) -> dict[str, str]:
    """Evaluate every run at N and 2N through the experiments grid with :func:`evaluate_checkpoint` (``workers``
    subprocesses of this file at a time, 0: in this process); returns ``{case: failure}``."""
    cases = [case for run in runs for case in eval_cases(run, out, epsilon)]
    return evaluate_cases(cases, episodes, EVAL_SEED, workers, what="run/N", evaluator=evaluate_checkpoint,
                          command=("-m", "benchmarks.vmas_baselines", "_evaluate"))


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
        for method in (*METHODS, "random"):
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
    """The three targets (module docstring), each ``{"met": bool | None, "detail": str, ...}``; None:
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


def _budget(meta: dict) -> str:
    if meta.get("seconds") is None:
        return f"{meta['frames']:,} frames"
    return f"{meta['seconds']:g} training seconds (at most {meta['frames']:,} frames)"


def markdown(table: dict, goals: dict, meta: dict, seconds: dict | None = None) -> str:
    """The report: one table per task (return, task metrics, return at 2N, transfer ratio, mean training
    seconds per run from ``seconds`` ``{(task, method): s}``), then the targets."""
    seconds = seconds or {}
    lines = [f"VMAS discovery, VMAS simple_tag (adversaries learn, the good agent flees) and UAV recon (N = 20): "
             f"{_budget(meta)} per run, seeds {meta['seeds']}, {meta['episodes']} seeded evaluation episodes "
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


def report(runs: list[TaskRun], args, out: Path, failed: dict[str, str]) -> dict:
    evals = {}
    for run in runs:
        for k in (TASKS[run.task].n, 2 * TASKS[run.task].n):
            data = read_json(eval_path(run, out, k))
            if data is not None:
                evals[(run.task, run.method, run.seed, k)] = data
    for name in dict.fromkeys(run.task for run in runs):
        for k in (TASKS[name].n, 2 * TASKS[name].n):
            data = read_json(random_path(name, out, k))
            if data is not None:
                evals[(name, "random", 0, k)] = data
    table = aggregate(evals)
    goals = targets(table)
    per_run = {}
    for run in runs:
        s = read_json(run.folder(out) / "summary.json")
        if s is not None:
            command = [*recipe(run.task, run.method, run.seed, args.frames, args.dtype, args.set, args.seconds),
                       f"training.out_dir={run.folder(out)}"]
            per_run[run.name] = {"task": run.task, "method": run.method, "seed": run.seed, "algo": run.algo,
                                 "frames": s["counters"]["frames"], "updates": s["counters"]["updates"],
                                 "train_seconds": s["counters"]["train_seconds"],
                                 "command": "torchrl-hgat train " + " ".join(command)}
    meta = {"command": args.command, "frames": args.frames, "seconds": args.seconds, "seeds": args.seeds,
            "episodes": args.episodes, "epsilon": args.epsilon, "machine": machine(("vmas",)),
            "wall_clock_hours": sum(r["train_seconds"] for r in per_run.values()) / 3600}
    by_method: dict = {}
    for r in per_run.values():
        by_method.setdefault((r["task"], r["method"]), []).append(r["train_seconds"])
    md = markdown(table, goals, meta, {k: sum(v) / len(v) for k, v in by_method.items()})
    if failed:
        md += "\nFailed:\n\n" + "".join(f"- {name}: {why}\n" for name, why in failed.items())
    (out / "vmas_baselines.md").write_text(md)
    result = {**meta, "tasks": {k: vars(v) for k, v in TASKS.items()}, "runs": per_run, "table": table,
              "targets": goals, "evaluations": {"|".join(map(str, k)): v for k, v in evals.items()}, "failed": failed}
    write_json(out / "vmas_baselines.json", result)
    for x in ("frames", "seconds"):
        curves(runs, out, x)
    print(md)
    return result


def _evaluate(argv: list[str]) -> int:
    """``_evaluate --checkpoint C --episodes K --epsilon E --seed S --out PATH [env.k=v ...]``: one case of the
    evaluation grid in a subprocess, :func:`evaluate_checkpoint`'s JSON written to PATH."""
    p = argparse.ArgumentParser(prog="python -m benchmarks.vmas_baselines _evaluate")
    p.add_argument("--checkpoint", required=True)
    p.add_argument("--episodes", type=int, required=True)
    p.add_argument("--epsilon", type=float, required=True)
    p.add_argument("--seed", type=int, required=True)
    p.add_argument("--out", type=Path, required=True)
    p.add_argument("overrides", nargs="*")
    args = p.parse_args(argv)
    torch.set_num_threads(1)
    result = evaluate_checkpoint(args.checkpoint, args.episodes, args.epsilon, args.seed, args.overrides)
    write_json(args.out, result)
    return 0


def main(argv=None) -> int:
    argv = sys.argv[1:] if argv is None else argv
    if argv[:1] == ["_evaluate"]:
        return _evaluate(argv[1:])
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0],
                                formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--frames", type=int, required=True, help="frames per run (rounded up to whole batches)")
    p.add_argument("--seconds", type=float, default=None,
                   help="budget of every run in training seconds as well (training.time_limit_minutes; collection "
                        "and updates count, checkpoints and evaluation do not); --frames stays the cap")
    p.add_argument("--seeds", type=int, default=3, help="seeds 0..S-1 of every (task, method)")
    p.add_argument("--episodes", type=int, default=64, help="evaluation episodes per (run, N)")
    p.add_argument("--epsilon", type=float, default=0.0, help="exploration epsilon at evaluation")
    p.add_argument("--out", default="runs/vmas_baselines", help="folder of the runs, evaluations and report (reused)")
    p.add_argument("--workers", type=int, default=2,
                   help="runs (and evaluations) at once, subprocesses with one thread each; 0: in this process")
    p.add_argument("--tasks", nargs="+", default=list(TASKS), choices=list(TASKS))
    p.add_argument("--methods", nargs="+", default=list(METHODS), choices=list(METHODS))
    p.add_argument("--dtype", default="fp32", choices=("fp32", "bf16", "auto"), help="model.dtype of every run")
    p.add_argument("--set", nargs="*", action="extend", default=[], help="train overrides for every run, e.g. model.hidden=64")
    args = p.parse_args(argv)
    for name in ("frames", "seeds", "episodes"):
        if getattr(args, name) < 1:
            p.error(f"--{name} must be >= 1")
    if args.workers < 0:
        p.error("--workers must be >= 0")
    try:  # every run's config, before anything runs
        check_reserved(args.set, "--set")
        runs = plan(args.tasks, args.methods, args.seeds, args.frames, args.dtype, args.set, args.seconds)
        configs = {run.point: parse_overrides(list(run.overrides)) for run in runs}
    except ValueError as err:
        p.error(str(err))
    args.command = command("vmas_baselines", argv)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    # a run trained (further) now loses its evaluations; a later sitting keeps each run's epsilon schedule
    failed = train_runs(runs, configs, out, args.workers, keep=KEEP,
                        stale=lambda run: [case.path for case in eval_cases(run, out, args.epsilon)])
    done = [run for run in runs if run.name not in failed]
    failed.update(run_evaluations(done, args.episodes, args.epsilon, out, args.workers))
    run_random(args.tasks, args.episodes, out, args.set)
    report(runs, args, out, failed)
    print(f"wrote {out / 'vmas_baselines.md'}, {out / 'vmas_baselines.json'}, {out / 'curves_frames.png'}, "
          f"{out / 'curves_seconds.png'}")
    if failed:
        print(f"{len(failed)} runs or evaluations failed: " + ", ".join(failed), file=sys.stderr)
        return 1
    return 0


if __name__ == "__main__":
    sys.exit(main())
