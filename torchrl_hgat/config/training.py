"""Training component: the schedule in frames and updates, optimiser, logging and checkpoints."""
from __future__ import annotations

import math
from dataclasses import dataclass

from ._field import option


@dataclass
class TrainingConfig:
    """Collection and update schedule (a frame = one world-step, holding every agent of that world)."""

    total_frames: int = option(200_000, "frames to collect in the whole run", min=1)
    time_limit_minutes: float = option(0.0, "stop (with a final checkpoint) after this much training time; 0: no limit", min=0)
    frames_per_batch: int = option(3200, "frames per collector batch (a multiple of env.num_envs)", min=1)
    updates_per_batch: int = option(32, "gradient updates after each collector batch", min=0)
    batch_size: int = option(128, "transitions per minibatch (paper: 128)", min=1)
    buffer_size: int = option(50_000, "replay buffer capacity in transitions (paper: 50K)", min=1)
    warmup_frames: int = option(3200, "frames collected before the first update", min=0)
    lr: float = option(1e-3, "Adam learning rate (paper: 1e-3); with lr_schedule, the rate at the start", gt=0)
    lr_schedule: str = option("constant", "learning rate against frames: constant (lr), or linear or cosine from lr "
                                          "at 0 frames to lr_end at total_frames (then lr_end)",
                              choices=("constant", "linear", "cosine"))
    lr_end: float = option(0.0, "the learning rate at total_frames under lr_schedule=linear|cosine", min=0)
    grad_clip: float = option(10.0, "max global gradient norm (0 disables clipping)", min=0)
    reward_scale: float = option(1.0, "rewards are multiplied by this in the loss")
    seed: int = option(0, "seed of torch, the env and the replay buffer")
    device: str = option("cpu", "device of the networks and the env")
    threads: int = option(0, "torch threads; 0: auto, torch's default (one per core) on an idle machine and one per "
                             "idle core on a busy one (threads on taken cores wait on each other); the log says "
                             "which", min=0)
    out_dir: str = option("runs/hgat", "folder for logs, checkpoints and plots")
    logger: str = option("csv", "TorchRL logger", choices=("csv", "wandb", "tensorboard", "none"))
    log_every: int = option(1, "log every this many collector batches", min=1)
    checkpoint_every: int = option(10, "write a checkpoint every this many collector batches (0: only at the end)", min=0)
    snapshot_minutes: float = option(0.0, "also keep checkpoint_<M>min.pt each time training passes a multiple of this "
                                          "many minutes (0: none)", min=0)
    eval_episodes: int = option(32, "episodes of the evaluation at the end of training (0 skips it)", min=0)
    eval_epsilon: float = option(0.3, "epsilon of that evaluation (paper protocol: 0.3)", min=0)
    eval_seed: int = option(10_000, "seed of that evaluation: its worlds and the policy's draws in chunk c of 64 "
                                    "episodes are seeded eval_seed + c, so a run's figures are the same on every call")
    progress: bool = option(True, "show a progress bar")
    fixed_groups: str = option("", "groups that do not learn but run a fixed policy, GROUP=POLICY[,GROUP=POLICY] (e.g. "
                                   "agent=flee_nearest_adversary on VMAS simple_tag, prey=flee_nearest_predator or "
                                   "predator=chase_nearest_prey on predator_prey: torchrl_hgat.heuristics."
                                   "FIXED_POLICIES); empty: every group learns", empty_ok=True)
    resume: str = option("", "checkpoint to resume from (counters, networks, optimiser, epsilon, RNG; the replay buffer "
                             "refills); the run keeps the checkpoint's config, and only total_frames, time_limit_minutes, "
                             "eval_episodes, eval_epsilon, eval_seed, progress, checkpoint_every, snapshot_minutes, "
                             "log_every and threads of training may change", empty_ok=True)

    def lr_at(self, frames: int) -> float:
        """The learning rate after ``frames`` frames: ``lr``, or ``lr`` -> ``lr_end`` over ``total_frames`` (linear, or
        half a cosine period) under ``lr_schedule``."""
        progress = min(frames / self.total_frames, 1.0)
        if self.lr_schedule == "linear":
            return self.lr * (1 - progress) + self.lr_end * progress
        if self.lr_schedule == "cosine":
            return self.lr_end + (self.lr - self.lr_end) * (1 + math.cos(math.pi * progress)) / 2
        return self.lr
