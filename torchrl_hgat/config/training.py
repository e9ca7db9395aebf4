"""Training component: the schedule in frames and updates, optimiser, logging and checkpoints."""
from __future__ import annotations

from dataclasses import dataclass, field


def _f(default, help: str, **meta):
    return field(default=default, metadata={"help": help, **meta})


@dataclass
class TrainingConfig:
    """Collection and update schedule (a frame = one world-step, holding every agent of that world)."""

    total_frames: int = _f(200_000, "frames to collect in the whole run")
    time_limit_minutes: float = _f(0.0, "stop (with a final checkpoint) after this much training time; 0: no limit")
    frames_per_batch: int = _f(3200, "frames per collector batch (a multiple of env.num_envs)")
    updates_per_batch: int = _f(32, "gradient updates after each collector batch")
    batch_size: int = _f(128, "transitions per minibatch (paper: 128)")
    buffer_size: int = _f(50_000, "replay buffer capacity in transitions (paper: 50K)")
    warmup_frames: int = _f(3200, "frames collected before the first update")
    lr: float = _f(1e-3, "Adam learning rate (paper: 1e-3)")
    grad_clip: float = _f(10.0, "max global gradient norm (0 disables clipping)")
    reward_scale: float = _f(1.0, "rewards are multiplied by this in the loss")
    seed: int = _f(0, "seed of torch, the env and the replay buffer")
    device: str = _f("cpu", "device of the networks and the env")
    threads: int = _f(0, "torch threads (0 keeps torch's default)")
    out_dir: str = _f("runs/hgat", "folder for logs, checkpoints and plots")
    logger: str = _f("csv", "TorchRL logger", choices=("csv", "wandb", "tensorboard", "none"))
    log_every: int = _f(1, "log every this many collector batches")
    checkpoint_every: int = _f(10, "write a checkpoint every this many collector batches (0: only at the end)")
    eval_episodes: int = _f(32, "episodes of the evaluation at the end of training (0 skips it)")
    eval_epsilon: float = _f(0.3, "epsilon of that evaluation (paper protocol: 0.3)")
    progress: bool = _f(True, "show a progress bar")
    resume: str = _f("", "checkpoint to resume from (counters, networks, optimiser, epsilon, RNG)")
