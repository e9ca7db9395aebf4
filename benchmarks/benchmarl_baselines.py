"""BenchMARL's own runner: MAPPO and IQL x {MLP, GNN, HGAT} on VMAS discovery, VMAS navigation and UAV recon
(N = 20), at equal frames, evaluated at N and 2N.

    python -m benchmarks.benchmarl_baselines --frames F [TASK=F ...] [--seeds 3] [--episodes 64] [--workers 2] [--out DIR]
        [--tasks discovery navigation uav_recon] [--algorithms mappo iql] [--models mlp gnn hgat]
        [--set SECTION.FIELD=VALUE ...] [--results KEEP] [--references FILE]

Every (task, algorithm, model, seed) is one ``benchmarl.experiment.Experiment`` in a subprocess of this file (one
torch thread), ``--workers`` at a time, in ``DIR/runs/TASK_ALGORITHM_MODEL_sSEED/``. Resumable: a run whose
``result.json`` was written with the same settings (frames, episodes, ``--set``) is skipped; an interrupted one
is restored from its latest BenchMARL checkpoint (``ExperimentConfig.restore_file``: weights, optimisers,
replay buffer, frame counters and this script's training history; every ``CHECKPOINT_BATCHES`` batches, the
latest kept, deleted once the result is written), or restarted where it has none; any other is redone from
scratch. ``--results KEEP`` copies every finished run's ``result.json`` to ``KEEP/NAME.json`` and counts one found
there as done: committed, it carries the finished runs to another machine (the run folders do not travel).

Tasks (``TASKS``), all with discrete actions:

- ``discovery``, ``navigation``: BenchMARL's VMAS task configs (``benchmarl/conf/task/vmas/*.yaml``: discovery
  N = 5 agents, 7 targets that respawn, shared reward; navigation N = 3) through
  ``torchrl_hgat.benchmarl.VmasEntityTask``: MLP and GNN read VMAS's own observation (what BenchMARL's
  ``VmasTask`` gives them, ``[N, 19]`` and ``[N, 18]``, sizes free of N), HGAT the entity layout of the same
  env; 5 actions (+x, -x, +y, -y, none; BenchMARL's discrete ``VmasTask`` has 9). Metric of discovery:
  ``covered`` (coverings in the episode / targets; may exceed 1, the targets respawn); navigation: none
  beyond the return (VMAS's reward).
- ``uav_recon``: ``torchrl_hgat.benchmarl.TorchrlHgatTask.UAV_RECON`` at N = 20 UAVs (120 PoIs, paper Table 1);
  MLP and GNN read the padded observation ``[N, 320]`` (its size grows with N), HGAT the entity layout.
  Metric: ``coverage``.

Models (``MODELS``): ``mlp``: BenchMARL's ``MlpConfig`` yaml (256, 256, tanh); ``gnn``: BenchMARL's ``GnnConfig``
yaml (``GraphConv``, add) with ``topology="full"`` (``from_pos`` needs ``pyg-lib``'s radius graph, not
installable here), then the MLP yaml, ``SequenceModelConfig`` with an intermediate size of 256; ``hgat``:
``HgatConfig`` (``HGAT``: hidden 128, 4 heads, one hop, no GRU, its default egocentric frame). Policies share
parameters in a group (BenchMARL's default); the critic (MAPPO) is the same model, centralised as BenchMARL builds
it.

Algorithms: BenchMARL's ``MappoConfig`` and ``IqlConfig`` yaml as they are; ``ExperimentConfig`` yaml but the
overrides of :func:`experiment_config`: ``max_n_frames = F``, the task's ``--frames`` (``F`` for every task,
``TASK=F`` for one; whole batches of ``min(6000, F)`` frames, the yaml's batch), the updates per batch ``UPDATES`` (MAPPO: ``on_policy_n_minibatch_iters`` = 15 passes over the
batch in minibatches of 400, 225 steps or 15 sample-gradients per frame, instead of the yaml's 45 passes; IQL:
60 steps of 128 instead of 1000, 1.28 sample-gradients per frame as in the VMAS benchmark; the yaml's would take
3x and 17x the CPU time), ``off_policy_memory_size = min(50,000, frames)`` (the yaml's 1M frames of
UAV recon are 64 GB), no loggers, no BenchMARL evaluation (ours below), checkpoints as above. ``--set`` overrides
any field: ``experiment.*``, ``algorithm.*`` (of those algorithms that have it), ``task.*`` (of those tasks that
have it), ``mlp.*`` (every BenchMARL MLP), ``gnn.*``, ``hgat.*``; values are YAML (``--set hgat.gru=true``).

Evaluation, at the end of every run: ``--episodes`` worlds (one episode each, seed 1000) of a fresh Experiment
of the task at N and at 2N into whose policy the trained policy's state dict is loaded
(``policy.load_state_dict``, as docs/benchmarl.md), actions deterministic (BenchMARL's
``evaluation_deterministic_actions``: MAPPO the mode, IQL greedy). Where the state dict does not fit (the input
of MLP and GNN on UAV recon is sized for N) the 2N entry records "cannot run" with torch's reason. Recorded:
the per-agent episode return (undiscounted sum of the group's reward, mean over its agents) and the metric at
the end of the episode, mean and std over the episodes.

Writes ``DIR/benchmarl_baselines.json`` (command, the machine block, settings, every run's frames, seconds,
evaluations and history; the table: mean +- std over seeds of each run's mean, one seed: +- std over its
episodes), ``DIR/benchmarl_baselines.md`` (the table) and ``DIR/curves_frames.png`` (training return of the
episodes ended in each batch against frames, mean over seeds, per task). ``--references FILE``
(``python -m benchmarks.benchmarl_references``'s ``references.json``, evaluated with the same episodes) adds to each task's table
the random policy and the best constant action (by the return at N) in the same evaluation worlds, and the runs
that evaluate to a constant action.
"""
from __future__ import annotations

import argparse
import json
import os
import shlex
import shutil
import subprocess
import sys
import tempfile
import time
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass, field, fields
from pathlib import Path

import torch
import yaml

from benchmarks.common import ROOT, at_end, command, machine, write_json
from torchrl_hgat.benchmarl import HgatConfig, TorchrlHgatTask, VmasEntityTask  # first: BenchMARL's aliases
from torchrl_hgat.plots import save_figure

from benchmarl.algorithms import IqlConfig, MappoConfig  # noqa: E402
from benchmarl.experiment import Experiment, ExperimentConfig  # noqa: E402
from benchmarl.experiment.callback import Callback  # noqa: E402
from benchmarl.models import GnnConfig, MlpConfig, SequenceModelConfig  # noqa: E402
from torchrl.envs.utils import ExplorationType, set_exploration_type  # noqa: E402


@dataclass(frozen=True)
class Task:
    """A benchmark task: its BenchMARL task (``env`` ``vmas``: ``VmasEntityTask[name]``; ``torchrl_hgat``:
    ``TorchrlHgatTask[name]``), its learning group, the config field of N, the metric (None: the return only)
    and the config it starts from beside BenchMARL's / the env's defaults."""

    name: str
    env: str
    group: str
    n_field: str
    metric: str | None
    config: dict = field(default_factory=dict)


TASKS = {
    "discovery": Task("discovery", "vmas", "agent", "n_agents", "covered"),
    "navigation": Task("navigation", "vmas", "agent", "n_agents", None),
    "uav_recon": Task("uav_recon", "torchrl_hgat", "uav", "n_uavs", "coverage", {"n_uavs": 20}),
}
ALGORITHMS = ("mappo", "iql")
MODELS = ("mlp", "gnn", "hgat")
TASK_LAYOUT = ("entity_dims", "observes", "state_scale", "sensing_range")  # HgatConfig fields that for_task fills
LABELS = {"mappo": "MAPPO", "iql": "IQL", "mlp": "MLP", "gnn": "GNN", "hgat": "HGAT"}
SECTIONS = ("experiment", "algorithm", "task", "mlp", "gnn", "hgat")
ALGORITHM_CONFIGS = {"mappo": MappoConfig, "iql": IqlConfig}
HGAT = {"hidden": 128, "heads": 4, "n_hops": 1, "gru": False}
BATCH = 6000  # BenchMARL's yaml: collected frames per batch (on- and off-policy)
UPDATES = {"on_policy_n_minibatch_iters": 15, "off_policy_n_optimizer_steps": 60}
MEMORY = 50_000
CHECKPOINT_BATCHES = 5
EVAL_SEED = 1000


# ------------------------------------------------------------------------------------------------ settings
def parse_sets(items, tasks, algorithms) -> dict[str, dict]:
    """``["hgat.hidden=64", ...]`` -> ``{section: {field: value}}`` (values parsed as YAML); ``ValueError`` naming
    ``--set`` and the allowed sections or fields for an item that fits none of the selected runs."""
    allowed = {"experiment": {f.name for f in fields(ExperimentConfig)} - {"save_folder", "restore_file"},
               "algorithm": {f.name for a in algorithms for f in fields(ALGORITHM_CONFIGS[a])},
               "task": {k for t in tasks for k in task_config(t)},
               "mlp": {f.name for f in fields(MlpConfig)}, "gnn": {f.name for f in fields(GnnConfig)},
               "hgat": {f.name for f in fields(HgatConfig)} - set(TASK_LAYOUT)}
    out = {s: {} for s in SECTIONS}
    for item in items:
        key, sep, text = item.partition("=")
        section, dot, name = key.partition(".")
        if not sep or not dot or section not in SECTIONS:
            raise ValueError(f"--set takes SECTION.FIELD=VALUE with SECTION one of {', '.join(SECTIONS)}; got {item!r}")
        if name not in allowed[section]:
            raise ValueError(f"--set {section}.{name}: no such field for the selected runs; {section} fields: "
                             f"{', '.join(sorted(allowed[section]))}")
        out[section][name] = yaml.safe_load(text)
    return out


def task_config(name: str) -> dict:
    """The task config of ``name`` before ``--set``: BenchMARL's VMAS yaml or the env's defaults, then ``Task.config``."""
    t = TASKS[name]
    enum = VmasEntityTask if t.env == "vmas" else TorchrlHgatTask
    return {**enum[name.upper()].get_task().config, **t.config}


def make_task(name: str, sets: dict, n: int | None = None):
    """The BenchMARL task of ``name`` with the ``task.*`` overrides it has, at ``n`` agents (None: its N)."""
    t = TASKS[name]
    config = task_config(name)
    config.update({k: v for k, v in sets["task"].items() if k in config})
    if n is not None:
        config[t.n_field] = n
    enum = VmasEntityTask if t.env == "vmas" else TorchrlHgatTask
    return enum[name.upper()].get_task(config)


def make_model(name: str, task, sets: dict):
    """The BenchMARL model config of ``name`` (``MODELS``) for ``task``, with its ``--set`` overrides."""
    def mlp():
        return _update(MlpConfig.get_from_yaml(), sets["mlp"])

    if name == "mlp":
        return mlp()
    if name == "gnn":
        gnn = _update(GnnConfig.get_from_yaml(), {"topology": "full", **sets["gnn"]})
        return SequenceModelConfig(model_configs=[gnn, mlp()], intermediate_sizes=[256])
    return HgatConfig.for_task(task, **{**HGAT, **sets["hgat"]})


def _update(config, values: dict):
    for k, v in values.items():
        setattr(config, k, v)
    return config


def experiment_overrides(frames: int, episodes: int, sets: dict) -> dict:
    """This benchmark's values of BenchMARL's ``ExperimentConfig`` fields (module docstring), then ``--set``'s."""
    batch = min(BATCH, frames)
    total = -(-frames // batch) * batch
    return {"max_n_frames": frames, "on_policy_collected_frames_per_batch": batch,
            "off_policy_collected_frames_per_batch": batch, **UPDATES,
            "off_policy_memory_size": min(MEMORY, total), "loggers": [], "create_json": False,
            "evaluation": False, "render": False, "evaluation_episodes": episodes,
            "checkpoint_interval": CHECKPOINT_BATCHES * batch, "keep_checkpoints_num": 1,
            "checkpoint_at_end": False, **sets["experiment"]}


def experiment_config(frames: int, episodes: int, sets: dict, folder: Path, restore: Path | None = None):
    """BenchMARL's ``ExperimentConfig`` yaml with :func:`experiment_overrides`, saving into ``folder``."""
    values = {**experiment_overrides(frames, episodes, sets), "save_folder": str(folder),
              "restore_file": None if restore is None else str(restore)}
    return _update(ExperimentConfig.get_from_yaml(), values)


# ------------------------------------------------------------------------------------------------ the runs
@dataclass(frozen=True)
class Run:
    task: str
    algorithm: str
    model: str
    seed: int

    @property
    def name(self) -> str:
        return f"{self.task}_{self.algorithm}_{self.model}_s{self.seed}"


def plan(tasks, algorithms, models, seeds: int) -> list[Run]:
    return [Run(t, a, m, s) for t in tasks for a in algorithms for m in models for s in range(seeds)]


def parse_frames(items: list[str], tasks: list[str]) -> dict[str, int]:
    """``--frames``' ``F`` (every task) and ``TASK=F`` (that task) as ``{task: frames}`` for every selected task."""
    default, frames = None, {}
    for item in items:
        name, _, text = item.rpartition("=")
        if name and name not in TASKS:
            raise ValueError(f"argument --frames: {item!r} names no task; tasks: {', '.join(TASKS)}")
        try:
            value = int(text)
        except ValueError:
            value = 0
        if value < 1:
            raise ValueError(f"argument --frames: takes F or TASK=F with F an integer >= 1, got {item!r}")
        if name:
            frames[name] = value
        else:
            default = value
    missing = [t for t in tasks if t not in frames and default is None]
    if missing:
        raise ValueError(f"argument --frames: no frames for {', '.join(missing)}: give F for every task or TASK=F")
    return {t: frames.get(t, default) for t in tasks}


def frames_text(frames: dict[str, int]) -> str:
    """``162,000`` when every task has the same frames, else ``discovery 162,000, uav_recon 60,000``."""
    if len(set(frames.values())) == 1:
        return f"{next(iter(frames.values())):,}"
    return ", ".join(f"{t} {f:,}" for t, f in frames.items())


def settings(args, task: str) -> dict:
    """What a run of ``task``'s result depends on beside the run itself; a result with other settings is redone."""
    return {"frames": args.frames[task], "episodes": args.episodes, "set": list(args.set)}


def _read(path: Path) -> dict | None:
    try:
        return json.loads(path.read_text())
    except (OSError, ValueError):
        return None


def finished(run: Run, args, out: Path) -> bool:
    """Whether ``run`` has a result of these settings: in ``DIR/runs/NAME/result.json``, or in ``--results`` (then
    copied into the run's folder, so that the report finds it)."""
    want, path = settings(args, run.task), out / "runs" / run.name / "result.json"
    result = _read(path)
    if result is not None and result["settings"] == want:
        return True
    kept = None if args.results is None else _read(Path(args.results) / f"{run.name}.json")
    if kept is None or kept["settings"] != want:
        return False
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(json.dumps(kept, indent=2, default=str))
    return True


def latest_checkpoint(folder: Path) -> Path | None:
    """The BenchMARL checkpoint of the most frames under ``folder`` (``*/checkpoints/checkpoint_<frames>.pt``)."""
    found = sorted(folder.glob("*/checkpoints/checkpoint_*.pt"), key=lambda p: int(p.stem.split("_")[-1]))
    return found[-1] if found else None


def make_experiment(run: Run, frames: int, episodes: int, sets: dict, folder: Path, n: int | None = None,
                    restore: Path | None = None, callbacks=()):
    """The BenchMARL ``Experiment`` of ``run`` at ``n`` agents (None: the task's N) saving into ``folder``."""
    task = make_task(run.task, sets, n)
    algorithm = ALGORITHM_CONFIGS[run.algorithm].get_from_yaml()
    algorithm = _update(algorithm, {k: v for k, v in sets["algorithm"].items() if hasattr(algorithm, k)})
    folder.mkdir(parents=True, exist_ok=True)
    return Experiment(task=task, algorithm_config=algorithm, model_config=make_model(run.model, task, sets),
                      seed=run.seed, config=experiment_config(frames, episodes, sets, folder, restore),
                      callbacks=list(callbacks))


class History(Callback):
    """A BenchMARL ``Callback`` keeping ``rows``: per collected batch ``{"frames", "return", metric}``, the mean over
    the episodes that ended in the batch of the per-agent episode return of ``group`` and the final ``metric`` (no
    episode ended: frames only); saved in and restored from BenchMARL's checkpoints."""

    def __init__(self, group: str, metric: str | None):
        super().__init__()
        self.group, self.metric, self.rows = group, metric, []

    def on_batch_collected(self, batch):
        done = batch.get(("next", "done")).squeeze(-1)
        row = {"frames": self.experiment.total_frames}
        if done.any():
            row["return"] = batch.get(("next", self.group, "episode_reward")).mean(-2).squeeze(-1)[done].mean().item()
            if self.metric is not None:
                row[self.metric] = batch.get(("next", "info", self.metric)).squeeze(-1)[done].mean().item()
        self.rows.append(row)

    def on_state_dict(self, state_dict):
        state_dict["history"] = list(self.rows)

    def on_load_state_dict(self, state_dict):
        self.rows = list(state_dict.get("history", []))

    def __getstate__(self):  # BenchMARL pickles its callbacks into config.pkl: without the experiment
        return {**self.__dict__, "experiment": None}


def evaluate(exp, group: str, metric: str | None) -> dict:
    """``{"episodes", "return": {"mean", "std"}, metric: {...}}`` of one deterministic episode in each of the
    ``evaluation_episodes`` worlds of ``exp.test_env`` (seeded ``EVAL_SEED``) under ``exp.policy``."""
    env = exp.test_env
    env.set_seed(EVAL_SEED)
    with torch.no_grad(), set_exploration_type(ExplorationType.DETERMINISTIC):
        td = env.rollout(exp.max_steps, policy=exp.policy, break_when_any_done=False)
    done = td.get(("next", "done")).squeeze(-1)  # [E, T]
    if not done.any(-1).all():
        raise RuntimeError(f"an evaluation episode did not end within max_steps = {exp.max_steps}")
    before = (done.long().cumsum(-1) - done.long()) == 0  # steps up to and including the first done
    first = before & done
    per_episode = {"return": (td.get(("next", group, "reward")).mean(-2).squeeze(-1) * before).sum(-1)}
    if metric is not None:
        per_episode[metric] = td.get(("next", "info", metric)).squeeze(-1)[first]
    stats = {k: {"mean": v.mean().item(), "std": v.std().item() if v.numel() > 1 else 0.0}
             for k, v in per_episode.items()}
    return {"episodes": done.shape[0], **stats}


def evaluate_at(run: Run, args, sets: dict, n: int, policy_state) -> dict:
    """The evaluation of ``policy_state`` in a fresh Experiment of ``run`` at ``n`` agents, or ``{"cannot_run":
    reason}`` where the state dict does not fit its policy."""
    t = TASKS[run.task]
    with tempfile.TemporaryDirectory() as tmp:
        exp = make_experiment(run, args.frames[run.task], args.episodes, sets, Path(tmp), n=n)
        try:
            exp.policy.load_state_dict(policy_state)
        except RuntimeError as err:
            lines = [s.strip() for s in str(err).splitlines() if "size mismatch" in s] or [str(err)]
            result = {"n": n, "cannot_run": lines[0]}
        else:
            start = time.time()
            result = {"n": n, **evaluate(exp, t.group, t.metric), "seconds": time.time() - start}
        exp.close()
    return result


def train_one(run: Run, args, out: Path) -> dict:
    """Train ``run`` (restored from its latest checkpoint if there is one), evaluate it at N and 2N, write and
    return ``DIR/runs/NAME/result.json``."""
    torch.set_num_threads(1)
    sets = parse_sets(args.set, [run.task], [run.algorithm])
    folder = out / "runs" / run.name
    restore = latest_checkpoint(folder)
    if restore is None:  # a fresh start: no stale BenchMARL experiment folder
        for old in folder.glob("*/config.pkl"):
            shutil.rmtree(old.parent)
    t = TASKS[run.task]
    history = History(t.group, t.metric)
    exp = make_experiment(run, args.frames[run.task], args.episodes, sets, folder, restore=restore,
                          callbacks=[history])
    n = exp.task.config[t.n_field]
    start, load_start = time.time(), os.getloadavg()[0]
    exp.run()
    train_wall = time.time() - start
    state = exp.policy.state_dict()
    result = {"run": run.name, "task": run.task, "algorithm": run.algorithm, "model": run.model, "seed": run.seed,
              "settings": settings(args, run.task), "frames": exp.total_frames, "iterations": exp.n_iters_performed,
              "train_seconds": exp.total_time, "train_wall_seconds_this_call": train_wall,
              "restored_from": None if restore is None else restore.relative_to(out).as_posix(),
              "n": n, "task_config": exp.task.config, "model_config": repr(exp.model_config),
              "algorithm_config": vars(exp.algorithm_config), "history": history.rows}
    result["eval"] = {"n": evaluate_at(run, args, sets, n, state), "2n": evaluate_at(run, args, sets, 2 * n, state)}
    result["run_seconds"] = time.time() - start  # this call: training and both evaluations
    result["load_average"] = [round(load_start, 2), round(os.getloadavg()[0], 2)]  # 1-minute, at start and end
    text = json.dumps(result, indent=2, default=str)
    (folder / "result.json").write_text(text)
    if args.results is not None:
        Path(args.results).mkdir(parents=True, exist_ok=True)
        (Path(args.results) / f"{run.name}.json").write_text(text)
    for ckpt in folder.glob("*/checkpoints"):
        shutil.rmtree(ckpt)
    return result


def _elapsed(start: float) -> str:
    s = int(time.time() - start)
    return f"{s // 3600}:{s // 60 % 60:02d}:{s % 60:02d}"


def train_runs(runs: list[Run], args, out: Path, argv: list[str]) -> None:
    """The unfinished runs, ``args.workers`` at a time, each ``python THIS _run TASK ALGO MODEL SEED ARGS`` with
    one thread, its output in ``DIR/runs/NAME/run.log``; a failed run is reported and left out."""
    pending = [r for r in runs if not finished(r, args, out)]
    print(f"{len(pending)} of {len(runs)} runs to train ({len(runs) - len(pending)} done already; "
          f"frames each: {frames_text(args.frames)}; {args.workers} at a time)", flush=True)
    start, ended = time.time(), []

    def one(i_run):
        i, run = i_run
        log = out / "runs" / run.name / "run.log"
        log.parent.mkdir(parents=True, exist_ok=True)
        resumed = " (restoring its checkpoint)" if latest_checkpoint(log.parent) else ""
        print(f"  [{i}/{len(pending)}] start {run.name}{resumed}; elapsed {_elapsed(start)}", flush=True)
        env = {**os.environ, "OMP_NUM_THREADS": "1",
               "PYTHONPATH": os.pathsep.join([str(ROOT), os.environ.get("PYTHONPATH", "")])}
        cmd = [sys.executable, "-m", "benchmarks.benchmarl_baselines", "_run", run.task, run.algorithm, run.model,
               str(run.seed), *argv]
        t0 = time.time()
        with open(log, "a") as f:
            f.write(f"$ {shlex.join(cmd)}\n")
            f.flush()
            proc = subprocess.run(cmd, stdout=f, stderr=subprocess.STDOUT, env=env)
        ended.append(run)
        result = _read(log.parent / "result.json")
        if proc.returncode != 0 or result is None:
            print(f"  [{i}/{len(pending)}] FAILED {run.name} (exit {proc.returncode}); see {log}", flush=True)
            return
        print(f"  [{i}/{len(pending)}] done {run.name} in {time.time() - t0:.0f} s ({result['frames']:,} frames); "
              f"{len(ended)}/{len(pending)} ended, elapsed {_elapsed(start)}", flush=True)

    with ThreadPoolExecutor(args.workers) as pool:
        list(pool.map(one, enumerate(pending, 1)))


# ------------------------------------------------------------------------------------------ report
def _stat(evals: list[dict], key: str) -> dict:
    """Mean and std over seeds of each seed's mean (one seed: its std over episodes)."""
    means = [e[key]["mean"] for e in evals]
    mu = sum(means) / len(means)
    std = (sum((m - mu) ** 2 for m in means) / (len(means) - 1)) ** 0.5 if len(means) > 1 else evals[0][key]["std"]
    return {"mean": mu, "std": std, "seeds": len(means)}


def aggregate(results: list[dict]) -> dict:
    """``{task: {"ALGO MODEL": {"n", "at_n", "at_2n", "cannot_run", "train_seconds", "frames"}}}``; ``at_*``:
    ``{"return": stat, metric: stat}`` (:func:`_stat`), ``at_2n`` None where some seed cannot run there."""
    table: dict = {}
    for task in TASKS:
        for algo in ALGORITHMS:
            for model in MODELS:
                rs = [r for r in results if (r["task"], r["algorithm"], r["model"]) == (task, algo, model)]
                if not rs:
                    continue
                keys = ["return"] + ([TASKS[task].metric] if TASKS[task].metric else [])
                row = {"n": rs[0]["n"], "seeds": [r["seed"] for r in rs], "frames": rs[0]["frames"],
                       "train_seconds": sum(r["train_seconds"] for r in rs) / len(rs)}
                for where in ("n", "2n"):
                    evals = [r["eval"][where] for r in rs]
                    blocked = [e["cannot_run"] for e in evals if "cannot_run" in e]
                    row[f"at_{where}"] = None if blocked else {k: _stat(evals, k) for k in keys}
                    if where == "2n":
                        row["cannot_run"] = blocked[0] if blocked else None
                table.setdefault(task, {})[f"{algo} {model}"] = row
    return table


def reference_rows(refs: dict, task: str) -> dict | None:
    """``{"random": {"n", "2n"}, "constant": {"name", "n", "2n"}, "matches"}`` of ``task`` from
    ``benchmarks.benchmarl_references``' JSON ``refs`` (each ``n``/``2n`` an evaluation: mean and std over its episodes); the
    constant action is the one of the highest return at N; None where ``refs`` has no entry for ``task``."""
    entry = refs["tasks"].get(task)
    if entry is None:
        return None
    pol = {where: entry[where]["policies"] for where in ("n", "2n")}
    best = max((k for k in pol["n"] if k != "random"), key=lambda k: pol["n"][k]["return"]["mean"])
    return {"random": {w: pol[w]["random"] for w in pol}, "constant": {"name": best, **{w: pol[w][best] for w in pol}},
            "matches": entry["matches"]}


def _fmt(at: dict | None, key: str, cannot: bool = False) -> str:
    if at is None:
        return "cannot run" if cannot else "–"
    return f"{at[key]['mean']:.3f} ± {at[key]['std']:.3f}"


def markdown(table: dict, meta: dict) -> str:
    """The report: what was run, then one table per task (return and metric at N and 2N, training s per run)."""
    s = meta["settings"]
    e = next(iter(meta["overrides"]["experiment"].values()))  # the updates per batch are the same for every task
    base = ExperimentConfig.get_from_yaml()
    mappo, iql = [f"{e.get(k, getattr(base, k))} {what} of {e.get(b, getattr(base, b))}" for k, what, b in
                  (("on_policy_n_minibatch_iters", "passes over the batch in minibatches", "on_policy_minibatch_size"),
                   ("off_policy_n_optimizer_steps", "steps", "off_policy_train_batch_size"))]
    hgat = ", ".join(f"{k} {v}" for k, v in meta["overrides"]["hgat"].items())
    lines = [f"BenchMARL {meta['machine']['benchmarl']}'s `Experiment`, MAPPO and IQL (their yaml) x MLP, GNN "
             f"(`GraphConv`, full graph, then the MLP) and HGAT (`HgatConfig`: {hgat}): "
             f"frames per run: {frames_text(s['frames'])} (whole batches of "
             f"{e['on_policy_collected_frames_per_batch']:,}), "
             f"seeds {meta['seeds']}, {s['episodes']} seeded deterministic evaluation episodes at N and 2N; mean ± "
             f"std over seeds of each run's mean (one seed: ± std over episodes). Return: undiscounted episode "
             f"return per agent. Updates per batch: MAPPO {mappo}, IQL {iql} (BenchMARL's yaml: 45 passes, 1000 "
             f"steps)" + (f"; `--set {' '.join(s['set'])}`" if s["set"] else "") + f". Command: `{meta['command']}`; "
             f"{meta['machine']['cores']} cores ({meta['machine']['cpu']}; 1-minute load average during the runs "
             f"{meta['run_load'][0]:.1f}–{meta['run_load'][1]:.1f}); "
             f"{meta['train_hours']:.2f} h of training in all.", ""]
    for task, rows in table.items():
        t = TASKS[task]
        n = next(iter(rows.values()))["n"]
        cols = ["return"] + ([t.metric] if t.metric else [])
        head = " | ".join(cols) + " | " + " | ".join(f"{c} at 2N = {2 * n}" for c in cols)
        lines += [f"**{task}** (N = {n}, group `{t.group}`, {s['frames'][task]:,} frames per run)", "", f"| algorithm | model | {head} | train s / run |",
                  "|---" * (3 + 2 * len(cols)) + "|"]
        for key, r in rows.items():
            algo, model = key.split()
            cells = [_fmt(r["at_n"], c) for c in cols] + [_fmt(r["at_2n"], c, r["cannot_run"] is not None) for c in cols]
            lines.append(f"| {LABELS[algo]} | {LABELS[model]} | " + " | ".join(cells) + f" | {r['train_seconds']:.0f} |")
        ref = meta.get("references", {}).get(task)
        if ref is not None:
            for label, at in (("random", ref["random"]), (f"constant {ref['constant']['name']}", ref["constant"])):
                lines.append(f"| reference | {label} | " + " | ".join(_fmt(at[w], c) for w in ("n", "2n") for c in cols)
                             + " | – |")
        blocked = [k for k, r in rows.items() if r["cannot_run"]]
        if blocked:
            reason = rows[blocked[0]]["cannot_run"]
            reason = "the value of shape" + reason.split("the value of shape", 1)[1] if "the value of shape" in reason else reason
            lines += ["", f"Cannot run at 2N ({', '.join(LABELS[a] + ' ' + LABELS[m] for a, m in map(str.split, blocked))}"
                          f"): the trained policy's state dict does not load into the policy at 2N, its input is sized "
                          f"for N (e.g. \"{reason}\"; every reason in the JSON)."]
        if ref is not None:
            same = ", ".join(f"{m['run']} ({m['action']}{', at N only' if m['at_2n'] is False else ''})" for m in ref["matches"])
            lines += ["", "Reference rows (`benchmarks.benchmarl_references`, the same evaluation worlds; ± std over episodes): "
                          "random, a uniform action per agent and step; constant, the action of the highest return at "
                          "N given to every agent at every step. Runs that evaluate to a constant action's figures at N: "
                          + (same or "none") + "."]
        lines.append("")
    return "\n".join(lines)


def curves(results: list[dict], out: Path) -> Path:
    """Per task: the training return (episodes ended in each batch) against frames, mean over seeds."""
    import numpy as np
    from matplotlib.figure import Figure
    from matplotlib.ticker import FuncFormatter

    tasks = [t for t in TASKS if any(r["task"] == t for r in results)]
    fig = Figure(figsize=(4.6 * max(1, len(tasks)), 3.6))
    axes = fig.subplots(1, max(1, len(tasks)), squeeze=False)[0]
    for ax, task in zip(axes, tasks):
        for algo in ALGORITHMS:
            for model in MODELS:
                series = [(np.array([h["frames"] for h in r["history"] if "return" in h]),
                           np.array([h["return"] for h in r["history"] if "return" in h]))
                          for r in results if (r["task"], r["algorithm"], r["model"]) == (task, algo, model)]
                series = [(x, y) for x, y in series if len(x)]
                if not series:
                    continue
                grid = np.unique(np.concatenate([x for x, _ in series]))
                mean = np.mean([np.interp(grid, x, y) for x, y in series], axis=0)
                ax.plot(grid, mean, marker="o" if len(grid) < 8 else None,
                        label=f"{LABELS[algo]} {LABELS[model]} ({len(series)})")
        ax.set_title(f"{task}: training return per agent")
        ax.set_xlabel("frames")
        ax.xaxis.set_major_formatter(FuncFormatter(lambda v, _: f"{v / 1000:g}K"))
        ax.grid(alpha=0.3)
        ax.legend(fontsize=7)
    fig.suptitle("BenchMARL runs: mean over seeds (seeds in brackets)")
    fig.tight_layout()
    return save_figure(fig, out / "curves_frames.png")


#: the packages whose versions the machine block records beside torch's
PACKAGES = ("benchmarl", "torch_geometric", "vmas")


def report(runs: list[Run], args, out: Path, meta: dict) -> dict:
    """Write ``DIR/benchmarl_baselines.json``, ``.md`` and ``curves_frames.png`` from the runs' results."""
    results = [r for run in runs if (r := _read(out / "runs" / run.name / "result.json"))]
    table = aggregate(results)
    sets = parse_sets(args.set, args.tasks, args.algorithms)
    defaults = HgatConfig()
    hgat = {**{f.name: getattr(defaults, f.name) for f in fields(HgatConfig) if f.name not in TASK_LAYOUT}, **HGAT,
            **sets["hgat"]}
    meta = {**meta, "settings": {"frames": args.frames, "episodes": args.episodes, "set": list(args.set)},
            "seeds": args.seeds, "machine": at_end(meta["machine"]),
            "train_hours": sum(r["train_seconds"] for r in results) / 3600,
            "run_load": [min((x for r in results for x in r["load_average"]), default=0.0),
                         max((x for r in results for x in r["load_average"]), default=0.0)],
            "overrides": {"experiment": {task: experiment_overrides(args.frames[task], args.episodes, sets)
                                         for task in args.tasks}, "hgat": hgat,
                          "gnn": {"topology": "full", "then": "MlpConfig yaml", "intermediate_sizes": [256]}}}
    if args.references is not None:
        refs = json.loads(Path(args.references).read_text())
        meta["references"] = {task: rows for task in args.tasks if (rows := reference_rows(refs, task))}
    md = markdown(table, meta)
    (out / "benchmarl_baselines.md").write_text(md)
    runs_out = {r["run"]: {k: r[k] for k in ("task", "algorithm", "model", "seed", "n", "frames", "iterations",
                                              "train_seconds", "run_seconds", "load_average", "restored_from", "eval",
                                              "history")}
                for r in results}
    data = {**meta, "runs": runs_out, "table": table}
    write_json(out / "benchmarl_baselines.json", data)
    if results:
        curves(results, out)
    print(md)
    return data


# ------------------------------------------------------------------------------------------------ main
def parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0],
                                formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--frames", nargs="+", required=True, metavar="F|TASK=F",
                   help="frames per run (rounded up to whole batches): F for every task, TASK=F for one "
                        "(e.g. --frames 162000 uav_recon=60000)")
    p.add_argument("--seeds", type=int, default=3, help="seeds 0..S-1 of every (task, algorithm, model)")
    p.add_argument("--episodes", type=int, default=64, help="evaluation episodes at N and at 2N")
    p.add_argument("--workers", type=int, default=2, help="runs at once (subprocesses, one thread each)")
    p.add_argument("--out", default="runs/benchmarl_baselines", help="folder of the runs and the report (reused)")
    p.add_argument("--results", default=None, metavar="KEEP",
                   help="folder that also receives every finished run's result (KEEP/NAME.json; commit it to "
                        "keep the runs across machines); a result there with the same settings counts as done")
    p.add_argument("--references", default=None, metavar="FILE",
                   help="the references.json of benchmarks.benchmarl_references (same --episodes): random and the best constant "
                        "action beside each task's table")
    p.add_argument("--tasks", nargs="+", default=list(TASKS), choices=list(TASKS))
    p.add_argument("--algorithms", nargs="+", default=list(ALGORITHMS), choices=list(ALGORITHMS))
    p.add_argument("--models", nargs="+", default=list(MODELS), choices=list(MODELS))
    p.add_argument("--set", nargs="+", action="extend", default=[], metavar="SECTION.FIELD=VALUE",
                   help=f"overrides of every run (repeatable: every --set adds); SECTION: {', '.join(SECTIONS)}")
    return p


def parse_args(argv: list[str]) -> argparse.Namespace:
    """The arguments; argparse's error (exit 2) naming the argument and its allowed values for bad input."""
    p = parser()
    args = p.parse_args(argv)
    for name in ("tasks", "algorithms", "models"):
        setattr(args, name, list(dict.fromkeys(getattr(args, name))))
    try:
        args.frames = parse_frames(args.frames, args.tasks)
    except ValueError as err:
        p.error(str(err))
    for name in ("seeds", "episodes", "workers"):
        if getattr(args, name) < 1:
            p.error(f"argument --{name}: must be >= 1, got {getattr(args, name)}")
    try:
        parse_sets(args.set, args.tasks, args.algorithms)
    except ValueError as err:
        p.error(str(err))
    if args.references is not None:
        refs = _read(Path(args.references))
        if refs is None or "tasks" not in refs:
            p.error(f"argument --references: {args.references!r} is not a references.json of benchmarks.benchmarl_references")
        if refs["episodes"] != args.episodes:
            p.error(f"argument --references: evaluated with {refs['episodes']} episodes, --episodes is {args.episodes}")
    return args


def main(argv=None) -> int:
    argv = sys.argv[1:] if argv is None else list(argv)
    if argv[:1] == ["_run"]:  # TASK ALGORITHM MODEL SEED ARGS: one run, in this process
        task, algo, model, seed = argv[1:5]
        args = parse_args(argv[5:])
        train_one(Run(task, algo, model, int(seed)), args, Path(args.out))
        return 0
    args = parse_args(argv)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    hidden = {args.out: "DIR", args.results: "KEEP", args.references: "REFERENCES"}  # no absolute path of this machine in the report
    shown = [hidden[a] if a in hidden and Path(a).is_absolute() else a for a in argv]
    meta = {"command": command("benchmarl_baselines", shown), "machine": machine(PACKAGES)}
    runs = plan(args.tasks, args.algorithms, args.models, args.seeds)
    train_runs(runs, args, out, argv)
    report(runs, args, out, meta)
    print(f"wrote {out / 'benchmarl_baselines.md'}, {out / 'benchmarl_baselines.json'}, {out / 'curves_frames.png'}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
