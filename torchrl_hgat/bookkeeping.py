"""The training loop's bookkeeping: versions and seeds, signals, episode statistics, the run log (history
rows, TorchRL logger, progress bar) and timed snapshots. Nothing here trains."""
from __future__ import annotations

import contextlib
import json
import logging
import os
import platform
import random
import signal
import sys
import threading
from pathlib import Path

import numpy as np
import torch
import torchrl
from tensordict import TensorDictBase
from torchrl.record.loggers import get_logger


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


def rng_state() -> dict:
    return {"torch": torch.get_rng_state(), "numpy": np.random.get_state(), "python": random.getstate()}


def set_rng_state(state: dict) -> None:
    torch.set_rng_state(state["torch"])
    np.random.set_state(state["numpy"])
    random.setstate(state["python"])


@contextlib.contextmanager
def quiet_torchrl():
    """TorchRL's INFO lines (e.g. "Initialized LazyTensorStorage") off for the block, unless the user chose a
    level with ``RL_LOGGING_LEVEL``: they would break the progress bar."""
    logger = logging.getLogger("torchrl")
    level = logger.level
    if "RL_LOGGING_LEVEL" not in os.environ:
        logger.setLevel(max(level, logging.WARNING))
    try:
        yield
    finally:
        logger.setLevel(level)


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


def episode_stats(data: TensorDictBase, groups) -> dict:
    """Means over the episodes that ended in a collector batch: metrics and each group's mean return."""
    done = data.get(("next", "done")).squeeze(-1)
    if not bool(done.any()):
        return {}
    stats = {f"episode/{k}": v[done].mean().item() for k, v in data.get(("next", "metrics")).items()}
    for g in groups:
        stats[f"episode/{g}_return"] = data.get(("next", g, "episode_reward"))[done].mean().item()
    stats["episode/count"] = int(done.sum())
    return stats


class RunLog:
    """One row per collector batch: appended to ``out_dir/history.jsonl``, sent to the TorchRL logger every
    ``log_every`` rows (``logger``: csv | wandb | tensorboard | none) and shown on a tqdm bar.

    wandb runs offline unless the user set it up (``WANDB_MODE``, or an API key): no test needs an account.
    """

    def __init__(self, out_dir: Path, training, config_dict: dict, frames_done: int, logger_state=None,
                 resumed: bool = False) -> None:
        self.history_path = out_dir / "history.jsonl"
        self.history = open(self.history_path, "a" if resumed else "w")
        self.log_every, self.rows = training.log_every, 0
        self.logger = None
        if training.logger != "none":
            wandb_mode = os.environ.get("WANDB_MODE") or ("online" if os.environ.get("WANDB_API_KEY") else "offline")
            self.logger = get_logger(training.logger, logger_name=str(out_dir / "logs"), experiment_name=out_dir.name,
                                     state_dict=logger_state,
                                     wandb_kwargs={"mode": wandb_mode, "project": "torchrl_hgat", "dir": str(out_dir)})
            if not resumed:
                self.logger.log_hparams({f"{section}.{k}": v for section, fields in config_dict.items()
                                         for k, v in fields.items()})
        self.bar = None
        if training.progress:
            from tqdm import tqdm

            self.bar = tqdm(total=training.total_frames, initial=frames_done, unit="frame", dynamic_ncols=True,
                            file=sys.stdout)

    def write(self, row: dict, new_frames: int) -> None:
        self.history.write(json.dumps(row) + "\n")
        self.history.flush()
        self.rows += 1
        if self.logger is not None and self.rows % self.log_every == 0:
            for key, value in row.items():
                self.logger.log_scalar(key, value, step=row["frames"])
        if self.bar is not None:
            self.bar.update(new_frames)
            shown = {k.split("/")[-1]: f"{v:.3g}" for k, v in row.items()
                     if k.startswith("episode/") and k != "episode/count"}
            self.bar.set_postfix(shown | {"eps": f"{row['epsilon']:.2f}"}, refresh=False)

    def logger_state(self):
        return self.logger.state_dict() if self.logger is not None and hasattr(self.logger, "state_dict") else None

    def close(self) -> None:
        self.history.close()
        if self.bar is not None:
            self.bar.close()


class Snapshots:
    """Names of the timed snapshots ``checkpoint_<M>min.pt`` due each time training passes a multiple of
    ``minutes`` minutes (none when ``minutes`` is 0)."""

    def __init__(self, minutes: float, train_seconds: float) -> None:
        self.every = 60 * minutes
        self.next = (train_seconds // self.every + 1) * self.every if self.every else None

    def due(self, train_seconds: float) -> str | None:
        if self.next is None or train_seconds < self.next:
            return None
        name = f"checkpoint_{self.next / 60:g}min.pt"
        self.next += self.every
        return name
