"""The training loop, top to bottom: collect -> store -> update -> log, for any registered algorithm.

The algorithm (``algo=NAME``, :mod:`torchrl_hgat.algorithms`) builds every agent group's network, the
collection policy, the loss, the target updater and the replay buffer; this loop only runs them. One learner
per agent group (UAV recon: ``uav``; predator–prey: ``predator`` and ``prey``), each with its own networks,
loss, target updater and optimiser; all share one TorchRL ``Collector`` and one buffer of whole world
transitions, from which each group samples its own minibatches. The GRU state before and after each step is
stored with the transition and the losses train one step from it (the authors' recipe). The groups of
``training.fixed_groups`` learn nothing: no network, learner or checkpoint entry; their fixed policies
(:data:`~torchrl_hgat.heuristics.FIXED_POLICIES`) act after the learning groups' (``Algorithm.with_fixed``).

Schedule, in frames (a frame = one world-step, every agent of that world): collect
``training.frames_per_batch`` frames, store them (after the algorithm's ``process_batch``, e.g. n-step
returns), then ``training.updates_per_batch`` updates per group on minibatches of ``training.batch_size``
transitions once ``training.warmup_frames`` are in; an on-policy algorithm's buffer holds only the batch
just collected and is emptied after its updates. Epsilon follows ``algorithm.epsilon_at(frames)``.

Collection runs in this process (``collector.backend=local``) or on Ray workers (``collector.backend=ray``,
:func:`make_collector`); the updates always run here.
"""
from __future__ import annotations

import copy
import dataclasses
import datetime
import functools
import json
import logging
import os
import signal
import sys
import time
from dataclasses import dataclass
from pathlib import Path

import torch
from torch import nn
from torchrl.collectors import Collector
from torchrl.objectives import LossModule

from .algorithms import Algorithm, get_algorithm
from .bookkeeping import (Estimate, GracefulStop, Interrupted, RunLog, Snapshots, Stopwatch, choose_threads,
                          episode_stats, quiet_torchrl, rng_state, seed_everything, set_rng_state, versions)
from .checkpoint import checkpoint_config, load_checkpoint, save_checkpoint
from .config import Config, ConfigError, check, check_extras, parse_overrides, to_dict
from .config.model import describe_dtype_choice
from .evaluation import describe, evaluate
from .heuristics import fixed_groups
from .modules import set_epsilon
from .paths import readable_file, writable_dir

#: the options a resumed run may change; everything else continues as the checkpoint was trained
RESUMABLE = {("training", k) for k in ("total_frames", "time_limit_minutes", "resume", "eval_episodes", "eval_epsilon",
                                       "eval_seed", "progress", "checkpoint_every", "snapshot_minutes", "log_every",
                                       "threads")}


@dataclass
class Learner:
    """What trains one agent group."""

    net: nn.Module
    loss: LossModule
    updater: object  # a TorchRL TargetNetUpdater, or None
    params: list  # the trained (online) parameters; the targets have requires_grad=False
    optimizer: torch.optim.Optimizer


def build_learners(algorithm: Algorithm, nets: dict) -> dict[str, Learner]:
    learners = {}
    for g, net in nets.items():
        loss = algorithm.make_loss(g, net)
        updater = algorithm.make_target_updater(loss)
        params = algorithm.train_parameters(loss)
        learners[g] = Learner(net, loss, updater, params, algorithm.make_optimizer(params))
    return learners


def check_schedule(cfg: Config) -> None:
    t = cfg.training
    if t.frames_per_batch % cfg.env.num_envs:
        raise ConfigError(f"training.frames_per_batch ({t.frames_per_batch}) must be a multiple of env.num_envs "
                          f"({cfg.env.num_envs})")
    if str(t.device).startswith("cuda") and not torch.cuda.is_available():
        raise ConfigError(f"training.device={t.device} but CUDA is not available on this machine; use training.device=cpu")
    c = cfg.collector
    if c.backend == "ray":
        if cfg.env.num_envs % c.num_workers:
            raise ConfigError(f"env.num_envs ({cfg.env.num_envs}) must be a multiple of collector.num_workers "
                              f"({c.num_workers}): each Ray worker simulates env.num_envs / num_workers worlds")
        if torch.device(t.device).type != "cpu":
            raise ConfigError(f"collector.backend=ray collects on CPU workers: training.device must be cpu, "
                              f"got {t.device!r}")
        import_ray()


def import_ray():
    """The ``ray`` module, or a :class:`ConfigError` saying how to install it.

    Ray's auto-connect is turned off (``RAY_ENABLE_AUTO_CONNECT=0``, read when ray is first imported): this
    package starts Ray explicitly, and a collector garbage-collected after ``ray.shutdown()`` would otherwise start or
    wait for an instance from its ``__del__``. Its workers run at the driver's priority (``RAY_worker_niceness=0``;
    Ray's default, 15, lets any other process on a busy machine starve the collection the driver waits for).
    """
    os.environ.setdefault("RAY_ENABLE_AUTO_CONNECT", "0")
    os.environ.setdefault("RAY_worker_niceness", "0")
    try:
        import ray
    except ImportError:
        raise ConfigError('collector.backend=ray needs ray, an optional extra: pip install -e ".[ray]"') from None
    return ray


def _worker_env(env_fn, num_envs: int, seed: int, threads: int):
    """A Ray worker's env, built in the worker: its torch threads and RNG (the policy's draws) set first."""
    torch.set_num_threads(threads)
    torch.manual_seed(seed)
    return env_fn(num_envs=num_envs, seed=seed)


def make_collector(cfg: Config, env_fn, policy, total_frames: int, seed: int):
    """The configured collector of ``total_frames`` frames and a function that shuts it down.

    ``env_fn(num_envs=..., seed=...)`` builds the env (picklable: Ray workers build theirs from it). Local: one
    TorchRL ``Collector`` over ``env_fn(seed=seed)``. Ray: a sync ``RayCollector`` of ``collector.num_workers``
    workers, worker ``i`` simulating ``env.num_envs / num_workers`` worlds seeded ``seed + i * 2**20``; each batch
    takes ``frames_per_batch / num_workers`` frames from every worker, so it is ``[env.num_envs, time]`` as a local
    one (worker ``i``'s worlds in the ``i``-th block of rows). Before every batch the workers receive the
    driver's policy weights, buffers included: the epsilon that the loop sets (``set_epsilon``) goes with them.
    The shutdown function also ends the Ray instance (or the connection to ``collector.ray_address``) when this
    call started it; a Ray already initialised in this process is used as it is.
    """
    t, c = cfg.training, cfg.collector
    if c.backend == "local":
        collector = Collector(env_fn(seed=seed), policy, frames_per_batch=t.frames_per_batch, total_frames=total_frames,
                              auto_register_policy_transforms=False)  # the algorithm's make_env adds what its policy needs
        return collector, collector.shutdown
    ray = import_ray()
    from torchrl.collectors.distributed import RayCollector

    started = not ray.is_initialized()
    if started:
        quiet = dict(include_dashboard=False, logging_level=logging.ERROR, log_to_driver=False)
        if c.ray_address:
            ray.init(address=c.ray_address, **quiet)
        else:  # a new instance, never one found on the machine
            ray.init(address="local", num_cpus=c.num_workers * c.worker_threads, **quiet)
    # TorchRL's Ray weight sync waits 60 s for the workers to join its gloo group; starting a worker (importing
    # torch, building the env) takes longer than that on a loaded machine
    from torchrl.weight_update import _ray as ray_weight_sync

    ray_weight_sync._DIST_TIMEOUT = max(ray_weight_sync._DIST_TIMEOUT, datetime.timedelta(minutes=10))
    try:
        envs = [functools.partial(_worker_env, env_fn, cfg.env.num_envs // c.num_workers, seed + (i << 20),
                                  c.worker_threads) for i in range(c.num_workers)]
        collector = RayCollector(envs, policy, frames_per_batch=t.frames_per_batch, total_frames=total_frames,
                                 sync=True, num_collectors=c.num_workers, update_after_each_batch=True,
                                 remote_configs={"num_cpus": c.worker_threads},
                                 collector_kwargs={"auto_register_policy_transforms": False},
                                 postproc=lambda td: td.reshape(-1, td.shape[-1]))  # [workers, worlds, T] -> [worlds, T]
        collector.update_policy_weights_(policy)
    except BaseException:
        if started:
            ray.shutdown()
        raise

    def shutdown():
        collector.shutdown()
        if started:
            ray.shutdown()

    return collector, shutdown


def resume_config(path) -> Config:
    """The config of the checkpoint at ``path``: the base on which a resumed run's changes are made."""
    return checkpoint_config(load_checkpoint(path))


def check_config(cfg: Config) -> Algorithm:
    """Every check of ``cfg`` before the first frame (ranges, extras, schedule, the algorithm's own); its algorithm."""
    check(cfg)
    check_extras(cfg)
    check_schedule(cfg)
    algorithm = get_algorithm(cfg)
    algorithm.check_model()
    algorithm.check()
    algorithm.check_dtype()
    algorithm.check_frame()
    fixed = fixed_groups(cfg)
    if fixed:
        fixed.check(cfg.env, cfg.env.make(num_envs=1))
    return algorithm


def train_from_overrides(overrides: list[str]) -> dict:
    """:func:`train` on ``key=value`` overrides as ``torchrl-hgat train`` takes them (each key once); with
    ``training.resume=PATH`` among them, on that checkpoint's config changed by the others."""
    resume = [o.partition("=")[2] for o in overrides if o.startswith("training.resume=")]
    if resume and resume[-1]:
        readable_file(resume[-1], "training.resume")
    base = resume_config(resume[-1]) if resume and resume[-1] else None  # a resumed run changes its own config
    return train(parse_overrides(overrides, base=base, once=True))


def _check_resume(cfg: Config, state: dict) -> None:
    """Refuse every change to the checkpoint's config that a resumed run cannot honour."""
    trained = checkpoint_config(state)
    if "losses" not in state:
        raise ConfigError(f"{cfg.training.resume!r} holds a policy only (torchrl-hgat export): it cannot resume training")
    changed = []
    for section in ("env", "algo", "model", "training"):  # the collector section may change
        old, new = getattr(trained, section), getattr(cfg, section)
        if type(old) is not type(new):
            changed.append(f"{section}={new.name} (checkpoint: {section}={old.name})")
            continue
        for f in dataclasses.fields(old):
            if (section, f.name) not in RESUMABLE and getattr(old, f.name) != getattr(new, f.name):
                changed.append(f"{section}.{f.name}={getattr(new, f.name)!r} (checkpoint: {getattr(old, f.name)!r})")
    if changed:
        raise ConfigError("cannot change on resume: " + ", ".join(changed) + "; a resumed run continues the "
                          "checkpoint's networks, optimiser and schedule, so only training."
                          + "|".join(sorted(k for _, k in RESUMABLE - {("training", "resume")}))
                          + " and collector.* may change")


class NonFiniteLoss(ValueError):
    """A loss turned ``nan`` or ``inf``; raised before that update is applied."""


def update(learners: dict[str, Learner], buffer, reward_scale: float = 1.0, grad_clip: float = 0.0,
           watch: Stopwatch | None = None) -> dict:
    """One gradient step per group on its own minibatch; returns the loss terms per group.

    Every group's loss is computed before any is applied, so a non-finite one raises :class:`NonFiniteLoss`
    with all networks as they were. ``watch`` times the parts: ``update/sample``, ``update/forward``,
    ``update/backward``, ``update/optim`` (clipping, the optimiser and the target update).
    """
    watch = watch or Stopwatch()
    outs = {}
    for g, ln in learners.items():
        with watch("update/sample"):
            batch = buffer.sample()
            if reward_scale != 1.0:
                batch.set(("next", g, "reward"), batch.get(("next", g, "reward")) * reward_scale)
        with watch("update/forward"):
            out = ln.loss(batch)
            total = sum(v for k, v in out.items() if k.startswith("loss_"))
            finite = bool(torch.isfinite(total))
        if not finite:
            terms = ", ".join(f"{k}={v.item():.3g}" for k, v in out.items() if k.startswith("loss_"))
            raise NonFiniteLoss(f"the {g!r} loss turned non-finite ({terms})")
        outs[g] = (out, total)
    logs = {}
    for g, (out, total) in outs.items():
        ln = learners[g]
        with watch("update/backward"):
            ln.optimizer.zero_grad(set_to_none=True)
            total.backward()
        with watch("update/optim"):
            if grad_clip > 0:
                torch.nn.utils.clip_grad_norm_(ln.params, grad_clip)
            ln.optimizer.step()
            if ln.updater is not None:
                ln.updater.step()
            logs[g] = {k: v.item() for k, v in out.items()}
    return logs


def set_learning_rate(learners: dict[str, Learner], lr: float) -> None:
    """Every group's optimiser runs its next updates at ``lr`` (``training.lr_schedule``)."""
    for ln in learners.values():
        for group in ln.optimizer.param_groups:
            group["lr"] = lr


def time_limit_reached(cfg: Config, counters: dict) -> bool:
    """Whether ``training.time_limit_minutes`` (0: none) is spent by ``counters["train_seconds"]`` (collection and
    updates; neither checkpoint writing nor the final evaluation counts)."""
    limit = cfg.training.time_limit_minutes
    return bool(limit) and counters["train_seconds"] >= 60 * limit


def learner_states(learners: dict[str, Learner]) -> dict:
    """Every group's loss (networks and targets) and optimiser state, as live references."""
    return {g: (ln.loss.state_dict(), ln.optimizer.state_dict()) for g, ln in learners.items()}


def load_learner_states(learners: dict[str, Learner], states: dict) -> None:
    for g, (loss, optimizer) in states.items():
        learners[g].loss.load_state_dict(loss)
        learners[g].optimizer.load_state_dict(optimizer)


def time_collection(collector, policy, watch: Stopwatch) -> bool:
    """Time the local collector's policy (``collect/policy``) and its env's simulation steps and resets
    (``collect/env``); False where collection runs elsewhere (Ray workers) and only its total is timed."""
    if not isinstance(collector, Collector):
        return False
    watch.time_module("collect/policy", policy)
    base = getattr(collector.env, "base_env", collector.env)
    base._step = watch.wrap("collect/env", base._step)
    base._reset = watch.wrap("collect/env", base._reset)
    return True


def train(cfg: Config) -> dict:
    """Run the configured training; returns a summary (paths, counters, final evaluation), also written to
    ``training.out_dir/summary.json`` (on an interrupted run too).

    With ``training.resume=PATH``, ``cfg`` is the checkpoint's config (:func:`resume_config`) with the changes
    wanted; only the :data:`RESUMABLE` options may differ from it.
    """
    with quiet_torchrl():
        return _train(cfg)


def _train(cfg: Config) -> dict:
    """The loop, top to bottom: build, then per batch collect -> store -> update -> log and checkpoint; finish."""
    run = _Training.build(cfg)
    try:
        while True:
            batch = run.collect()
            if batch is None:
                break
            run.store(batch)
            if not run.update(batch):
                run.roll_back(batch)
                break
            run.log(batch)
            run.write_checkpoints()
            if run.stop or time_limit_reached(cfg, run.counters):
                break
    finally:
        run.close()
    return run.finish()


@dataclass
class _Batch:
    """One collector batch on its way through the loop: its data and episode statistics, the counters from before
    it (where a batch cut short rolls back to), when it started, and what its updates and schedule gave."""

    data: object
    stats: dict
    before: dict
    started: float
    losses: dict = dataclasses.field(default_factory=dict)
    scheduled: dict = dataclasses.field(default_factory=dict)
    epsilon: float = 0.0


@dataclass
class _Training:
    """Everything one run of :func:`train` holds; each method is a named step of the loop (:func:`_train`)."""

    cfg: Config
    algorithm: Algorithm
    out_dir: Path
    nets: dict
    learners: dict[str, Learner]
    counters: dict
    policy: object
    buffer: object
    scratch: list
    run_log: RunLog
    snapshots: Snapshots
    collector: object
    shutdown_collector: object
    batches: object
    watch: Stopwatch
    timed_parts: bool
    start: float
    stop: GracefulStop
    groups: list[str]
    all_groups: list[str]
    estimate: Estimate
    failure: NonFiniteLoss | None = None
    _saved: dict | None = None  # the learners' states before this batch's updates (update/snapshot)

    # ------------------------------------------------------------------------------------------ build
    @classmethod
    def build(cls, cfg: Config) -> _Training:
        """Check ``cfg`` (and the checkpoint it resumes), set threads and seeds, then build the networks, learners
        (restored from the checkpoint), policy, buffer, logger and collector."""
        state = None
        if cfg.training.resume:
            state = load_checkpoint(readable_file(cfg.training.resume, "training.resume"))
            _check_resume(cfg, state)
        algorithm = check_config(cfg)
        t = cfg.training
        out_dir = writable_dir(t.out_dir, "training.out_dir")
        _round_total_frames(t)
        _set_threads_and_report_choices(cfg, algorithm)
        seed_everything(t.seed)

        env = cfg.env.make(num_envs=1, seed=t.seed)
        nets = algorithm.build_networks(env)  # the learning groups' (none for training.fixed_groups)
        groups, all_groups = list(nets), list(env.group_map)
        learners = build_learners(algorithm, nets)
        counters = {"frames": 0, "updates": 0, "iterations": 0, "episodes": 0, "train_seconds": 0.0}
        if state is not None:
            for g, ln in learners.items():
                ln.loss.load_state_dict(state["losses"][g])
                ln.optimizer.load_state_dict(state["optimizers"][g])
            counters.update(state["counters"])
            set_rng_state(state["rng"])
        remaining = t.total_frames - counters["frames"]
        if remaining <= 0:
            raise ConfigError(f"training.total_frames ({t.total_frames}) is already reached by the checkpoint "
                              f"({counters['frames']} frames): raise it to continue")

        policy = algorithm.with_fixed(algorithm.collection_policy(nets, algorithm.epsilon_at(counters["frames"])))
        buffer = algorithm.replay_buffer()
        scratch = [(g, k) for g in all_groups for k in (*algorithm.scratch_keys, "episode_reward")]
        scratch += [("next", g, "episode_reward") for g in all_groups] + [("next", "metrics"), "metrics", "collector"]
        log = RunLog(out_dir, t, to_dict(cfg), counters["frames"], state.get("logger") if state else None,
                     resumed=state is not None, show_epsilon=algorithm.explores_by_epsilon)
        estimate = Estimate(t.total_frames, "frame", "training", write=log.say,
                            deadline=60 * t.time_limit_minutes if t.time_limit_minutes else None)
        snapshots = Snapshots(t.snapshot_minutes, counters["train_seconds"])
        collector, shutdown_collector = make_collector(cfg, functools.partial(algorithm.make_env, nets), policy,
                                                       remaining, seed=t.seed + counters["iterations"])
        watch = Stopwatch()
        timed_parts = time_collection(collector, policy, watch)
        start = time.time() - counters["train_seconds"]
        return cls(cfg, algorithm, out_dir, nets, learners, counters, policy, buffer, scratch, log, snapshots,
                   collector, shutdown_collector, iter(collector), watch, timed_parts, start, GracefulStop(), groups,
                   all_groups, estimate)

    # ------------------------------------------------------------------------------------------ per batch
    def collect(self) -> _Batch | None:
        """The next collector batch, counted (frames, iterations, episodes); None when the collector is done."""
        started, before = time.perf_counter(), dict(self.counters)
        with self.watch("collect"):
            data = next(self.batches, None)
            if data is None:
                return None
            self.counters["frames"] += data.numel()
            self.counters["iterations"] += 1
            stats = episode_stats(data, self.all_groups)
            self.counters["episodes"] += stats.get("episode/count", 0)
        return _Batch(data, stats, before, started)

    def store(self, batch: _Batch) -> None:
        """The batch, less the acting-only entries and after the algorithm's ``process_batch``, into the buffer."""
        with self.watch("store"):
            self.buffer.extend(self.algorithm.process_batch(batch.data.exclude(*self.scratch), self.groups).reshape(-1))

    def update(self, batch: _Batch) -> bool:
        """``training.updates_per_batch`` updates once the warm-up is in (the learning rate of the schedule set
        first); then an on-policy buffer is emptied and epsilon follows the frames. False where a stop or a
        non-finite loss (kept in :attr:`failure`) cut the updates short."""
        t = self.cfg.training
        owed, done = t.updates_per_batch if self.counters["frames"] >= t.warmup_frames else 0, 0
        batch.scheduled = {"lr": t.lr_at(self.counters["frames"])} if t.lr_schedule != "constant" else {}
        if batch.scheduled:
            set_learning_rate(self.learners, batch.scheduled["lr"])
        with self.watch("update"):
            with self.watch("update/snapshot"):  # what a batch cut short rolls back to
                self._saved = copy.deepcopy(learner_states(self.learners)) if owed else None
            while done < owed and not self.stop:
                try:
                    batch.losses = update(self.learners, self.buffer, t.reward_scale, t.grad_clip, self.watch)
                except NonFiniteLoss as err:
                    self.failure = err
                    break
                done += 1
                self.counters["updates"] += 1
        if done < owed:
            return False
        if self.algorithm.on_policy:
            self.buffer.empty()
        batch.epsilon = self.algorithm.epsilon_at(self.counters["frames"])
        set_epsilon(self.policy, batch.epsilon)
        self.counters["train_seconds"] = time.time() - self.start
        return True

    def roll_back(self, batch: _Batch) -> None:
        """A batch cut short: the networks and counters as they were before it, which a resumed run collects again
        (so its counters end as an uninterrupted run's)."""
        load_learner_states(self.learners, self._saved)
        self.counters.update({k: v for k, v in batch.before.items() if k != "train_seconds"})
        self.counters["train_seconds"] = time.time() - self.start
        self.watch.take()

    def log(self, batch: _Batch) -> None:
        """One history row: counters, epsilon, the scheduled learning rate, throughput, episode statistics, every
        group's loss terms and the batch's timers."""
        seconds = self.watch.take()
        timers = {"time/batch": time.perf_counter() - batch.started, "time/collect": seconds.get("collect", 0.0),
                  "time/store": seconds.get("store", 0.0), "time/update": seconds.get("update", 0.0),
                  **{f"time/update_{k}": seconds.get(f"update/{k}", 0.0)
                     for k in ("snapshot", "sample", "forward", "backward", "optim")}}
        if self.timed_parts:
            timers["time/collect_policy"] = seconds.get("collect/policy", 0.0)
            timers["time/collect_env"] = seconds.get("collect/env", 0.0)
            timers["time/collect_other"] = (timers["time/collect"] - timers["time/collect_policy"]
                                            - timers["time/collect_env"])
        c = self.counters
        self.run_log.write({"frames": c["frames"], "updates": c["updates"], "seconds": c["train_seconds"],
                        "epsilon": batch.epsilon, **batch.scheduled,
                        "frames_per_second": c["frames"] / max(c["train_seconds"], 1e-9), **batch.stats,
                        **{f"train/{g}_{k}": v for g, d in batch.losses.items() for k, v in d.items()}, **timers},
                       batch.data.numel())
        self.estimate.update(c["frames"], now=c["train_seconds"])  # from the end of the first batch (the start-up)

    def write_checkpoints(self) -> None:
        """The checkpoint every ``training.checkpoint_every`` batches and the snapshot due; their writing is not
        training time (``training.time_limit_minutes``)."""
        t, writing = self.cfg.training, time.time()
        if t.checkpoint_every and self.counters["iterations"] % t.checkpoint_every == 0:
            self.checkpoint()
        if name := self.snapshots.due(self.counters["train_seconds"]):
            self.checkpoint(name)
        self.start += time.time() - writing

    def checkpoint(self, name: str = "checkpoint.pt") -> Path:
        """Write ``out_dir/name``: config, counters, epsilon, networks, losses, optimisers, RNG and logger state."""
        return save_checkpoint(self.out_dir / name, {
            "config": to_dict(self.cfg), "counters": dict(self.counters),
            "epsilon": self.algorithm.epsilon_at(self.counters["frames"]),
            "networks": {g: ln.net.state_dict() for g, ln in self.learners.items()},
            "losses": {g: ln.loss.state_dict() for g, ln in self.learners.items()},
            "optimizers": {g: ln.optimizer.state_dict() for g, ln in self.learners.items()},
            "rng": rng_state(), "logger": self.run_log.logger_state(), "versions": versions()})

    # ------------------------------------------------------------------------------------------ finish
    def close(self) -> None:
        """Give Ctrl-C back, shut the collector down, close the logger (on every way out of the loop)."""
        self.stop.restore()
        self.shutdown_collector()
        self.run_log.close()

    def finish(self) -> dict:
        """The last checkpoint and ``summary.json``; a non-finite loss or a stop raises after writing them (a stop:
        :class:`~torchrl_hgat.bookkeeping.Interrupted` naming the checkpoint); else the final evaluation
        (``training.eval_episodes``), whose figures go into the summary (a stop in it raises ``Interrupted`` with
        ``trained`` set, the summary written without them)."""
        t, c = self.cfg.training, self.counters
        seconds = max(c["train_seconds"], 1e-9)
        summary = {"checkpoint": str(self.checkpoint()), "history": str(self.run_log.history_path), "counters": c,
                   "throughput": {"frames_per_second": c["frames"] / seconds,
                                  "updates_per_second": c["updates"] / seconds},
                   "interrupted": bool(self.stop), "time_limit_reached": time_limit_reached(self.cfg, c),
                   "versions": versions(), "config": to_dict(self.cfg)}
        if self.failure is not None:
            summary["stopped"] = str(self.failure)
            self._write_summary(summary)
            raise NonFiniteLoss(f"{self.failure} in batch {c['iterations'] + 1}: training stopped; "
                                f"{summary['checkpoint']} holds the networks from before that batch ({c['frames']} "
                                f"frames, {c['updates']} updates; try a lower training.lr, training.grad_clip > 0 or a "
                                f"smaller training.reward_scale)")
        if self.stop:
            self._write_summary(summary)
            print(f"\ninterrupted: checkpoint written to {summary['checkpoint']}", file=sys.stderr)
            raise Interrupted(self.stop.signum, checkpoint=summary["checkpoint"])
        if t.eval_episodes:
            try:
                summary["evaluation"] = self.evaluate()
            except KeyboardInterrupt as err:  # training is over: its checkpoint and summary stay, without figures
                self._write_summary(summary)
                print(f"\ninterrupted in the final evaluation: training is complete, checkpoint written to "
                      f"{summary['checkpoint']}", file=sys.stderr)
                raise Interrupted(getattr(err, "signum", signal.SIGINT), checkpoint=summary["checkpoint"], trained=True) from None
            print("evaluation: " + describe({**summary["evaluation"], "checkpoint": summary["checkpoint"],
                                              "env": vars(self.cfg.env)}))
        self._write_summary(summary)
        return summary

    def evaluate(self) -> dict:
        """The trained policy over ``training.eval_episodes`` episodes at ``training.eval_epsilon``, its worlds and
        draws seeded from ``training.eval_seed``."""
        t, algorithm, nets = self.cfg.training, self.algorithm, self.nets
        for net in nets.values():
            net.eval()
        metrics = evaluate(lambda n, s: algorithm.make_env(nets, num_envs=n, seed=t.eval_seed + s),
                           lambda env: algorithm.with_fixed(algorithm.policy(nets, t.eval_epsilon)),
                           t.eval_episodes, seed=t.eval_seed, progress=t.progress)
        return {"epsilon": t.eval_epsilon, "episodes": t.eval_episodes, "seed": t.eval_seed, "metrics": metrics}

    def _write_summary(self, summary: dict) -> None:
        (self.out_dir / "summary.json").write_text(json.dumps(summary, indent=2))


def _round_total_frames(t) -> None:
    """``training.total_frames`` up to a whole number of batches, said on stderr where it changes."""
    if t.total_frames % t.frames_per_batch:
        rounded = -(-t.total_frames // t.frames_per_batch) * t.frames_per_batch
        print(f"training.total_frames={t.total_frames} rounded up to {rounded}, a whole number of batches of "
              f"training.frames_per_batch={t.frames_per_batch}", file=sys.stderr)
        t.total_frames = rounded


def _set_threads_and_report_choices(cfg: Config, algorithm: Algorithm) -> None:
    """Torch's thread count (``training.threads``), and on stderr why, with what ``auto`` chose for
    ``model.dtype`` and ``model.frame``."""
    threads, why = choose_threads(cfg.training.threads)
    torch.set_num_threads(threads)
    print(why, file=sys.stderr)
    if cfg.model.dtype == "auto":
        print(describe_dtype_choice(cfg.model.dtype, cfg.training.device) if algorithm.bf16 else
              f"model.dtype=auto -> fp32 (algo={cfg.algo.name} runs in fp32 only)", file=sys.stderr)
    if cfg.model.frame == "auto":
        print(f"model.frame=auto -> {algorithm.frame()} (" + ("its networks read the egocentric frame)"
              if algorithm.egocentric else f"algo={cfg.algo.name}'s networks read absolute states)"), file=sys.stderr)
