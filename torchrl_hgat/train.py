"""HGAT training, top to bottom: env -> networks -> policy -> collector -> replay -> losses -> updates.

``algo=hgat_vb``: a Q-network per group, :class:`RecurrentDQNLoss`, ``HardUpdate``, epsilon-greedy.
``algo=hgat_ac``: an actor and a critic per group (:class:`ActorCritic`), :class:`HGATActorCriticLoss`,
``SoftUpdate``, epsilon-categorical; the critic runs during collection too so that its GRU state is stored.

One learner per agent group (UAV recon: ``uav``; predator–prey: ``predator`` and ``prey``), each with its
own networks, loss, target updater and optimiser; all share one collector and one replay buffer of whole
world transitions, from which each group samples its own minibatches. The GRU state before and after each
step is stored with the transition and the loss trains one step from it (the authors' recipe).

Schedule, in frames (a frame = one world-step, every agent of that world): collect
``training.frames_per_batch`` frames, then ``training.updates_per_batch`` updates per group on minibatches of
``training.batch_size`` transitions, after ``training.warmup_frames``. Epsilon stays at ``algo.eps_init`` for
``algo.eps_hold_frames``, then falls linearly to ``algo.eps_end`` over ``algo.eps_decay_frames``. With
``algo.n_steps > 1`` each collector batch becomes n-step transitions (:class:`AgentMultiStep`) before it
enters the replay buffer.
"""
from __future__ import annotations

import json
import os
import platform
import random
import signal
import sys
import threading
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import torch
import torchrl
from tensordict.nn import TensorDictSequential
from torchrl.collectors import Collector
from torchrl.data import LazyTensorStorage, TensorDictReplayBuffer
from torchrl.envs import Compose, RewardSum, TransformedEnv
from torch import nn
from torchrl.objectives import HardUpdate, SoftUpdate
from torchrl.record.loggers import get_logger

from .checkpoint import load_checkpoint, save_checkpoint
from .config import Config, from_dict, to_dict
from .evaluation import evaluate
from .modules import HGATActor, HGATCritic, HGATQNet, EpsilonCategorical, egreedy_policy, make_recurrent_transform
from .objectives import AgentMultiStep, HGATActorCriticLoss, RecurrentDQNLoss


def versions() -> dict:
    """Versions and machine, recorded with every result."""
    import tensordict

    return {"torch": torch.__version__, "torchrl": torchrl.__version__, "tensordict": tensordict.__version__,
            "python": platform.python_version(), "machine": platform.machine(),
            "cores": os.cpu_count(), "torch_threads": torch.get_num_threads()}


def seed_everything(seed: int) -> None:
    random.seed(seed)
    np.random.seed(seed)
    torch.manual_seed(seed)


# ------------------------------------------------------------------------------------------ building blocks
class ActorCritic(nn.Module):
    """The actor and the critic of one agent group (HGAT-AC), checkpointed as one module."""

    def __init__(self, actor: HGATActor, critic: HGATCritic) -> None:
        super().__init__()
        self.actor, self.critic = actor, critic
        self.group = actor.group


def build_networks(cfg: Config, env, groups=None) -> dict:
    """Per agent group (``groups`` or all of ``env.group_map``): an :class:`HGATQNet` (HGAT-VB) or an
    :class:`ActorCritic` (HGAT-AC), shapes read from the env."""
    groups = list(env.group_map) if groups is None else list(groups)
    kwargs = cfg.model.kwargs(cfg.training.device)
    nets = {}
    for g in groups:
        if cfg.algo.name == "hgat_ac":
            nets[g] = ActorCritic(HGATActor.from_env(env, group=g, hidden_key="actor_hidden", **kwargs),
                                  HGATCritic.from_env(env, group=g, hidden_key="critic_hidden", **kwargs))
        else:
            nets[g] = HGATQNet.from_env(env, group=g, **kwargs)
    return {g: net.to(cfg.training.device) for g, net in nets.items()}


def _modules(nets: dict) -> list:
    """The TensorDict modules inside ``nets`` (a Q-network, or an actor and a critic, per group)."""
    return [m for net in nets.values() for m in ((net.actor, net.critic) if isinstance(net, ActorCritic) else (net,))]


def make_env(cfg: Config, nets: dict, num_envs: int | None = None, seed: int | None = None):
    """The configured env with episode-return bookkeeping and the networks' recurrent state."""
    base = cfg.env.make(num_envs=num_envs, seed=seed, device=cfg.training.device)
    groups = list(base.group_map)
    transforms = [RewardSum(in_keys=[(g, "reward") for g in groups], out_keys=[(g, "episode_reward") for g in groups])]
    recurrent = [m for m in _modules(nets) if m.gru]
    if recurrent:
        transforms.append(make_recurrent_transform(base, *recurrent))
    return TransformedEnv(base, Compose(*transforms))


def make_policy(nets: dict, eps: float, with_critic: bool = False) -> TensorDictSequential:
    """Every group's exploring policy: epsilon-greedy over Q-values, or epsilon-categorical over the actor
    (with the critic run beside it when ``with_critic``, as in training). ``set_epsilon`` changes epsilon."""
    parts = []
    for net in nets.values():
        if isinstance(net, ActorCritic):
            explore = EpsilonCategorical(net.group, eps_init=eps, logits_key=net.actor.out_name)
            parts.append(TensorDictSequential(net.actor, *([net.critic] if with_critic else []), explore))
        else:
            parts.append(egreedy_policy(net, eps_init=eps))
    return TensorDictSequential(*parts)


def set_epsilon(policy: TensorDictSequential, eps: float) -> None:
    for group_policy in policy:
        group_policy[-1].eps.fill_(eps)


def epsilon_at(cfg: Config, frames: int) -> float:
    a = cfg.algo
    progress = min(max(frames - a.eps_hold_frames, 0) / max(a.eps_decay_frames, 1), 1.0)
    return a.eps_init + (a.eps_end - a.eps_init) * progress


@dataclass
class Learner:
    """What trains one agent group."""

    net: nn.Module
    loss: RecurrentDQNLoss | HGATActorCriticLoss
    updater: HardUpdate | SoftUpdate
    params: list  # the trained (online) parameters; the targets have requires_grad=False
    optimizer: torch.optim.Optimizer


def build_learners(cfg: Config, nets: dict) -> dict[str, Learner]:
    learners = {}
    for g, net in nets.items():
        if isinstance(net, ActorCritic):
            loss = HGATActorCriticLoss(net.actor, net.critic, gamma=cfg.algo.gamma, loss_function=cfg.algo.loss_function)
            updater = SoftUpdate(loss, tau=cfg.algo.tau)
        else:
            loss = RecurrentDQNLoss(net, gamma=cfg.algo.gamma, double_dqn=cfg.algo.double_dqn,
                                    loss_function=cfg.algo.loss_function)
            updater = HardUpdate(loss, value_network_update_interval=cfg.algo.target_update_interval)
        params = [p for p in loss.parameters() if p.requires_grad]
        learners[g] = Learner(net, loss, updater, params, torch.optim.Adam(params, lr=cfg.training.lr))
    return learners


def check_schedule(cfg: Config) -> None:
    t = cfg.training
    if t.frames_per_batch % cfg.env.num_envs:
        raise ValueError(f"training.frames_per_batch ({t.frames_per_batch}) must be a multiple of env.num_envs "
                         f"({cfg.env.num_envs})")
    for key in ("total_frames", "frames_per_batch", "batch_size", "buffer_size"):
        if getattr(t, key) < 1:
            raise ValueError(f"training.{key} must be >= 1, got {getattr(t, key)}")
    if not 0 <= cfg.algo.eps_end <= 1 or not 0 <= cfg.algo.eps_init <= 1:
        raise ValueError("algo.eps_init and algo.eps_end must lie in [0, 1]")
    if cfg.algo.n_steps < 1:
        raise ValueError(f"algo.n_steps must be >= 1, got {cfg.algo.n_steps}")


# --------------------------------------------------------------------------------------------- the run
class GracefulStop:
    """Ctrl-C (SIGINT) or SIGTERM asks the training loop to stop at its next update and write a checkpoint;
    a second signal aborts at once. Truthy once a stop was asked. Installed only in the main thread."""

    def __init__(self) -> None:
        self.signum = None
        self._previous = {}
        if threading.current_thread() is threading.main_thread():
            self._previous = {s: signal.signal(s, self._handle) for s in (signal.SIGINT, signal.SIGTERM)}

    def _handle(self, signum, frame) -> None:
        if self.signum is not None:
            raise KeyboardInterrupt
        self.signum = signum
        print("\nstopping at the next update (signal again to abort)", file=sys.stderr)

    def restore(self) -> None:
        for s, handler in self._previous.items():
            signal.signal(s, handler)

    def __bool__(self) -> bool:
        return self.signum is not None


def update(learners: dict, buffer, cfg: Config) -> dict:
    """One gradient step per group on its own minibatch; returns the mean loss terms per group."""
    logs = {}
    for g, ln in learners.items():
        batch = buffer.sample()
        if cfg.training.reward_scale != 1.0:
            batch.set(("next", g, "reward"), batch.get(("next", g, "reward")) * cfg.training.reward_scale)
        out = ln.loss(batch)
        ln.optimizer.zero_grad(set_to_none=True)
        sum(v for k, v in out.items() if k.startswith("loss_")).backward()
        if cfg.training.grad_clip > 0:
            torch.nn.utils.clip_grad_norm_(ln.params, cfg.training.grad_clip)
        ln.optimizer.step()
        ln.updater.step()
        logs[g] = {k: v.item() for k, v in out.items()}
    return logs


def episode_stats(data, groups) -> dict:
    """Means over the episodes that ended in a collector batch: metrics and each group's mean return."""
    done = data.get(("next", "done")).squeeze(-1)
    if not bool(done.any()):
        return {}
    stats = {f"episode/{k}": v[done].mean().item() for k, v in data.get(("next", "metrics")).items()}
    for g in groups:
        stats[f"episode/{g}_return"] = data.get(("next", g, "episode_reward"))[done].mean().item()
    stats["episode/count"] = int(done.sum())
    return stats


def train(cfg: Config) -> dict:
    """Run the configured training; returns a summary (paths, counters, final evaluation)."""
    check_schedule(cfg)
    state = None
    if cfg.training.resume:
        state = load_checkpoint(cfg.training.resume)
        resumed = from_dict(state["config"])
        for key in ("total_frames", "time_limit_minutes", "resume"):  # all else continues as it was
            setattr(resumed.training, key, getattr(cfg.training, key))
        cfg = resumed
    t = cfg.training
    if t.threads:
        torch.set_num_threads(t.threads)
    seed_everything(t.seed)
    out_dir = Path(t.out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)

    probe = cfg.env.make(num_envs=1, seed=t.seed)
    nets = build_networks(cfg, probe)
    learners = build_learners(cfg, nets)
    counters = {"frames": 0, "updates": 0, "iterations": 0, "episodes": 0, "train_seconds": 0.0}
    if state is not None:
        for g, ln in learners.items():
            ln.loss.load_state_dict(state["losses"][g])
            ln.optimizer.load_state_dict(state["optimizers"][g])
        counters.update(state["counters"])
        torch.set_rng_state(state["rng"]["torch"])
        np.random.set_state(state["rng"]["numpy"])
        random.setstate(state["rng"]["python"])

    env = make_env(cfg, nets, seed=t.seed + counters["iterations"])
    policy = make_policy(nets, epsilon_at(cfg, counters["frames"]), with_critic=True)
    remaining = t.total_frames - counters["frames"]
    if remaining <= 0:
        raise ValueError(f"training.total_frames ({t.total_frames}) is already reached by the checkpoint "
                         f"({counters['frames']} frames): raise it to continue")
    collector = Collector(env, policy, frames_per_batch=t.frames_per_batch, total_frames=remaining)
    buffer = TensorDictReplayBuffer(storage=LazyTensorStorage(t.buffer_size, device=t.device), batch_size=t.batch_size)
    groups = list(nets)
    drop = [(g, k) for g in groups for k in ("action_value", "chosen_action_value", "logits", "episode_reward")]
    drop += [("next", g, "episode_reward") for g in groups] + [("next", "metrics"), "metrics", "collector"]
    multistep = AgentMultiStep(cfg.algo.n_steps, cfg.algo.gamma, groups) if cfg.algo.n_steps > 1 else None

    logger = None
    if t.logger != "none":
        exp_name = out_dir.name
        # wandb runs offline unless the user set it up (WANDB_MODE, or an API key); no test needs an account
        wandb_mode = os.environ.get("WANDB_MODE") or ("online" if os.environ.get("WANDB_API_KEY") else "offline")
        logger = get_logger(t.logger, logger_name=str(out_dir / "logs"), experiment_name=exp_name,
                            state_dict=state.get("logger") if state else None,
                            wandb_kwargs={"mode": wandb_mode, "project": "torchrl_hgat", "dir": str(out_dir)})
        if state is None:
            logger.log_hparams({f"{section}.{k}": v for section, fields in to_dict(cfg).items()
                                for k, v in fields.items()})

    def checkpoint(name: str = "checkpoint.pt") -> Path:
        return save_checkpoint(out_dir / name, {
            "config": to_dict(cfg), "counters": dict(counters), "epsilon": epsilon_at(cfg, counters["frames"]),
            "networks": {g: ln.net.state_dict() for g, ln in learners.items()},
            "losses": {g: ln.loss.state_dict() for g, ln in learners.items()},
            "optimizers": {g: ln.optimizer.state_dict() for g, ln in learners.items()},
            "rng": {"torch": torch.get_rng_state(), "numpy": np.random.get_state(), "python": random.getstate()},
            "logger": logger.state_dict() if logger is not None and hasattr(logger, "state_dict") else None,
            "versions": versions()})

    history_path = out_dir / "history.jsonl"
    history = open(history_path, "a" if state is not None else "w")
    bar = None
    if t.progress:
        from tqdm import tqdm

        bar = tqdm(total=t.total_frames, initial=counters["frames"], unit="frame", dynamic_ncols=True,
                   file=sys.stdout)
    start = time.time() - counters["train_seconds"]
    snapshot_every = 60 * t.snapshot_minutes
    next_snapshot = (counters["train_seconds"] // snapshot_every + 1) * snapshot_every if snapshot_every else None
    stop = GracefulStop()
    try:
        for data in collector:
            counters["frames"] += data.numel()
            counters["iterations"] += 1
            stats = episode_stats(data, groups)
            counters["episodes"] += stats.get("episode/count", 0)
            transitions = data.exclude(*drop)
            buffer.extend((multistep(transitions) if multistep is not None else transitions).reshape(-1))
            losses = {}
            if counters["frames"] >= t.warmup_frames:
                for _ in range(t.updates_per_batch):
                    if stop:
                        break
                    losses = update(learners, buffer, cfg)
                    counters["updates"] += 1
            eps = epsilon_at(cfg, counters["frames"])
            set_epsilon(policy, eps)
            counters["train_seconds"] = time.time() - start

            row = {"frames": counters["frames"], "updates": counters["updates"], "seconds": counters["train_seconds"],
                   "epsilon": eps, "frames_per_second": counters["frames"] / max(counters["train_seconds"], 1e-9),
                   **stats, **{f"train/{g}_{k}": v for g, d in losses.items() for k, v in d.items()}}
            history.write(json.dumps(row) + "\n")
            history.flush()
            if logger is not None and counters["iterations"] % t.log_every == 0:
                for key, value in row.items():
                    logger.log_scalar(key, value, step=counters["frames"])
            if bar is not None:
                bar.update(data.numel())
                shown = {k.split("/")[-1]: f"{v:.3g}" for k, v in row.items()
                         if k.startswith("episode/") and k != "episode/count"}
                bar.set_postfix(shown | {"eps": f"{eps:.2f}"}, refresh=False)
            if t.checkpoint_every and counters["iterations"] % t.checkpoint_every == 0:
                checkpoint()
            if next_snapshot is not None and counters["train_seconds"] >= next_snapshot:
                checkpoint(f"checkpoint_{next_snapshot / 60:g}min.pt")
                next_snapshot += snapshot_every
            if stop or (t.time_limit_minutes and counters["train_seconds"] >= 60 * t.time_limit_minutes):
                break
    finally:
        stop.restore()
        collector.shutdown()
        history.close()
        if bar is not None:
            bar.close()
    final = checkpoint()
    if stop:
        print(f"\ninterrupted: checkpoint written to {final}", file=sys.stderr)
        raise KeyboardInterrupt
    summary = {"checkpoint": str(final), "history": str(history_path), "counters": counters, "versions": versions(),
               "config": to_dict(cfg)}
    if t.eval_episodes:
        for net in nets.values():
            net.eval()
        summary["evaluation"] = {"epsilon": t.eval_epsilon, "episodes": t.eval_episodes, "metrics": evaluate(
            lambda n, s: make_env(cfg, nets, num_envs=n, seed=10_000 + s), lambda env: make_policy(nets, t.eval_epsilon),
            t.eval_episodes)}
        print("evaluation (eps={}): ".format(t.eval_epsilon) + "  ".join(
            f"{k} {v['mean']:.3f} ± {v['std']:.3f}" for k, v in summary["evaluation"]["metrics"].items()))
    (out_dir / "summary.json").write_text(json.dumps(summary, indent=2))
    return summary
