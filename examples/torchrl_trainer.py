"""HGAT-VB on UAV recon, trained by TorchRL's own ``torchrl.trainers.Trainer`` and its hooks.

    python examples/torchrl_trainer.py [--frames 200000] [--out runs/torchrl_trainer] [--eval-episodes 32]
                                       [key=value ...]        # any config override, e.g. env.n_uavs=10

The pieces are the project's (``get_algorithm(cfg)``: networks, env, epsilon-greedy policy, RecurrentDQNLoss,
HardUpdate, replay buffer); the loop is TorchRL's: a ``Collector`` feeds the ``Trainer`` and everything else
is a hook at one of the Trainer's stages. TorchRL hooks used as they are: ``ReplayBufferTrainer`` (its
``extend``/``sample``), ``DefaultOptimizationStepper``, ``TargetNetUpdaterHook``, ``LogScalar``,
``CountFramesLog`` and a ``CSVLogger``. Our own small hooks, each where a TorchRL one does not fit the
recurrent, per-agent-group layout (the reasons are in the comments): storing, the warm-up, epsilon,
episode metrics and the progress line. Logs go to ``--out/hgat_vb/scalars/*.csv``, the trained network to
``--out/networks.pt``; the last line printed is the result: the coverage of the episodes of the last
batches and of a greedy (epsilon = 0) evaluation.
"""
from __future__ import annotations

import argparse
import math
import time
from pathlib import Path
from types import SimpleNamespace

import torch
from torchrl.collectors import Collector
from torchrl.record.loggers.csv import CSVLogger
from torchrl.trainers import (CountFramesLog, DefaultOptimizationStepper, LogScalar, ReplayBufferTrainer,
                              TargetNetUpdaterHook, Trainer)

from torchrl_hgat.algorithms import get_algorithm
from torchrl_hgat.config import parse_overrides
from torchrl_hgat.evaluation import evaluate
from torchrl_hgat.modules import set_epsilon

#: the run's config before the command line's overrides: the config defaults (the paper's world: 20 UAVs,
#: 120 PoIs, T = 100; 32 worlds, batches of 3200 frames, 32 updates each) with a small fp32 network for a CPU
DEFAULTS = ["model.hidden=64", "model.dtype=fp32"]


def build_trainer(cfg, out_dir=None, verbose: bool = True) -> SimpleNamespace:
    """A TorchRL ``Trainer`` for ``cfg`` (one agent group, e.g. UAV recon), with its parts: ``trainer``,
    ``algo``, ``nets``, ``policy``, ``loss``, ``buffer`` and ``history`` (the episode metrics of each batch).
    ``out_dir``: where the CSV logger writes (None: no logger); ``verbose``: print a line per batch."""
    t = cfg.training
    torch.manual_seed(t.seed)
    algo = get_algorithm(cfg)  # HGAT-VB unless algo=... says otherwise
    nets = algo.build_networks(cfg.env.make(num_envs=1, seed=t.seed))  # {"uav": HGATQNet}
    groups = list(nets)
    if len(groups) != 1:  # a Trainer drives one loss and one optimizer
        raise ValueError(f"this example trains one agent group; {cfg.env.name} has {groups}")
    group = groups[0]

    # --- the pieces: env (RewardSum, InitTracker, GRU-state primer), policy, collector, loss, buffer
    env = algo.make_env(nets, seed=t.seed)
    policy = algo.collection_policy(nets, algo.epsilon_at(0))  # writes (group, "action")
    collector = Collector(env, policy, frames_per_batch=t.frames_per_batch, total_frames=t.total_frames)
    loss = algo.make_loss(group, nets[group])  # reads ("next", group, "reward") and the stored GRU states
    optimizer = algo.make_optimizer(algo.train_parameters(loss))  # Adam on the online network only
    buffer = algo.replay_buffer()  # LazyTensorStorage(training.buffer_size), uniform minibatches
    logger = CSVLogger(exp_name=cfg.algo.name, log_dir=str(out_dir)) if out_dir is not None else None

    # DefaultOptimizationStepper: loss_* summed, backward, global-norm clip at clip_norm, Adam step -- the
    # project's update as it is. (Passing only optimizer= would install the deprecated OptimizerHook.)
    trainer = Trainer(collector=collector, total_frames=t.total_frames, frame_skip=1,
                      optim_steps_per_batch=t.updates_per_batch, loss_module=loss, optimizer=optimizer,
                      optimization_stepper=DefaultOptimizationStepper(), clip_norm=t.grad_clip or None,
                      logger=logger, log_interval=0, progress_bar=False)

    # --- batch_process: store the batch [num_envs, T] as flat one-step transitions. ReplayBufferTrainer's
    # extend is used, but (1) not with flatten_tensordicts=True: it sets ("next","truncated")[..., -1] = True,
    # meant as "the last step of each trajectory", which on the root flag [num_envs, T, 1] indexes the trailing
    # singleton dim and marks *every* transition truncated; and (2) not registered as it is, since a
    # batch_process op that returns a TensorDict replaces the batch for all later hooks, and the logging hooks
    # need what we do not store: the acting-only entries (Q-values), the episode returns and the metrics.
    # The losses train one step from the GRU states stored with each transition, so flattening loses nothing.
    rb = ReplayBufferTrainer(buffer, batch_size=t.batch_size)
    scratch = [(group, k) for k in (*algo.scratch_keys, "episode_reward")]
    scratch += [("next", group, "episode_reward"), ("next", "metrics"), "metrics", "collector"]

    def store(batch):
        rb.extend(algo.process_batch(batch.exclude(*scratch), groups).reshape(-1))  # n-step returns if asked
        # returns None: the Trainer keeps the whole batch for the hooks below

    trainer.register_op("batch_process", store)

    # --- process_optim_batch: a minibatch from the buffer (ReplayBufferTrainer.sample). The Trainer's own
    # warm-up is collector.init_random_frames, but with it the collector acts by env.rand_action *instead of
    # the policy*, so those transitions would not hold the network's GRU states; we skip the updates instead
    # until training.warmup_frames are stored (the Trainer ends a batch's updates on StopIteration, as
    # ReplayBufferTrainer(iterate=True) raises at the end of its buffer).
    def sample(batch):
        if len(buffer) < t.warmup_frames:
            raise StopIteration
        minibatch = rb.sample(batch)
        if t.reward_scale != 1.0:
            minibatch[("next", group, "reward")] *= t.reward_scale
        return minibatch

    trainer.register_op("process_optim_batch", sample)

    # --- post_optim: the hard target copy. TargetNetUpdaterHook.register() puts it at post_steps (once per
    # collected batch); HardUpdate counts its calls, and HGAT-VB copies every algo.target_update_interval
    # *updates*, so we register the same hook after every optimisation step.
    trainer.register_op("post_optim", TargetNetUpdaterHook(algo.make_target_updater(loss)))

    # --- post_steps: epsilon. TorchRL anneals with policy.step(frames) (EGreedyModule: linear eps_init ->
    # eps_end over annealing_num_steps); the algorithm's schedule (algo.epsilon_at) also holds epsilon for
    # eps_hold_frames, so we set it from the frame count. UpdateWeights is not needed: the Collector runs
    # `policy` itself, in this process on the same device, so it always acts with the trained weights.
    eps = {"now": algo.epsilon_at(0)}  # the epsilon that collects the next batch

    def anneal_epsilon():
        eps["now"] = algo.epsilon_at(trainer.collected_frames)
        set_epsilon(policy, eps["now"])

    trainer.register_op("post_steps", anneal_epsilon)

    # --- pre_steps_log: TorchRL's loggers as they are for frames and rewards; LogScalar's default key is a
    # root ("next", "reward"), which a multi-agent env has not: point it at the group's per-agent reward.
    CountFramesLog(frame_skip=1).register(trainer)
    LogScalar(("next", group, "reward"), "train/reward").register(trainer)

    # Episode metrics: LogScalar averages every step of the batch (masked only by ("collector","mask")), but
    # coverage/fairness/energy are running values, to be read where an episode ends ("next","done").
    history = []

    def log_episodes(batch):
        done = batch.get(("next", "done")).squeeze(-1)
        if not done.any():
            return None
        out = {f"episode/{k}": v[done].mean().item() for k, v in batch.get(("next", "metrics")).items()}
        out["episode/return"] = batch.get(("next", group, "episode_reward"))[done].mean().item()
        out["epsilon"] = eps["now"]  # pre_steps_log runs before post_steps: the epsilon of this batch
        history.append(out)
        return out

    trainer.register_op("pre_steps_log", log_episodes)

    # --- post_optim_complete_log / post_steps_log: the progress line (the Trainer logs the averaged losses
    # and optim_steps itself; we keep the last total loss, HGAT-VB's TD loss, to print it)
    last, start = {"loss": math.nan}, time.time()

    def keep_loss(optim_steps, losses):
        if losses is not None:
            last["loss"] = sum(v for k, v in losses.items() if k.startswith("loss_")).item()

    def print_progress(batch):
        if verbose:
            ep = history[-1] if history else {}
            print(f"frames {trainer.collected_frames:>8}/{t.total_frames}  eps {ep.get('epsilon', math.nan):.3f}  "
                  f"loss {last['loss']:.4f}  coverage {ep.get('episode/coverage', math.nan):.3f}  "
                  f"buffer {len(buffer)}  {time.time() - start:.0f}s", flush=True)

    trainer.register_op("post_optim_complete_log", keep_loss)
    trainer.register_op("post_steps_log", print_progress)
    return SimpleNamespace(trainer=trainer, algo=algo, nets=nets, policy=policy, loss=loss, buffer=buffer,
                           history=history)


def main(argv=None) -> dict:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--frames", type=int, default=200_000, help="frames to collect (a frame = one world-step)")
    parser.add_argument("--out", default="runs/torchrl_trainer", help="folder for the CSV logs and networks.pt")
    parser.add_argument("--seed", type=int, default=0, help="seed of torch, the env and the replay buffer")
    parser.add_argument("--eval-episodes", type=int, default=32, help="greedy evaluation episodes at the end (0: none)")
    parser.add_argument("overrides", nargs="*", help="config overrides key=value (torchrl-hgat train --help)")
    args = parser.parse_args(argv)
    cfg = parse_overrides([*DEFAULTS, f"training.total_frames={args.frames}", f"training.seed={args.seed}",
                           *args.overrides])
    if cfg.training.threads:
        torch.set_num_threads(cfg.training.threads)

    run = build_trainer(cfg, out_dir=args.out)
    print(f"training {cfg.algo.name} on {cfg.env.name} for {cfg.training.total_frames} frames "
          f"with torchrl.trainers.Trainer ...")
    run.trainer.train()
    torch.save({g: net.state_dict() for g, net in run.nets.items()}, Path(args.out) / "networks.pt")

    recent = [h["episode/coverage"] for h in run.history[-5:]]
    result = {"frames": run.trainer.collected_frames, "train_coverage": sum(recent) / max(len(recent), 1)}
    line = f"result: {result['frames']} frames, coverage {result['train_coverage']:.3f} (episodes of the last " \
           f"{len(recent)} batches, exploring)"
    if args.eval_episodes:
        for net in run.nets.values():
            net.eval()
        metrics = evaluate(lambda n, s: run.algo.make_env(run.nets, num_envs=n, seed=10_000 + s),
                           lambda env: run.algo.policy(run.nets, 0.0), args.eval_episodes, seed=10_000)
        result["eval"] = metrics
        line += f", greedy evaluation {metrics['coverage']['mean']:.3f} ± {metrics['coverage']['std']:.3f} " \
                f"({args.eval_episodes} episodes)"
    print(line)
    return result


if __name__ == "__main__":
    main()
