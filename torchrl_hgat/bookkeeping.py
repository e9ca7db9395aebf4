"""The training loop's bookkeeping: versions and seeds, signals and interrupts, time estimates, episode statistics,
the run log (history rows, TorchRL logger, progress bar) and timed snapshots. Nothing here trains."""
from __future__ import annotations

import contextlib
import json
from collections import defaultdict
import logging
import os
import platform
import random
import signal
import sys
import threading
import time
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


def cpu_model() -> str:
    """The CPU's model name as ``lscpu`` prints it (``platform.processor()`` where lscpu is missing)."""
    import subprocess

    try:
        out = subprocess.run(["lscpu"], capture_output=True, text=True, check=True).stdout
    except (OSError, subprocess.CalledProcessError):
        return platform.processor()
    return next((line.split(":", 1)[1].strip() for line in out.splitlines() if line.startswith("Model name")),
                platform.processor())


def busy_cores(seconds: float = 0.25) -> float | None:
    """How many of this machine's cores other processes kept busy over the next ``seconds`` (Linux: from
    ``/proc/stat`` and this process's own CPU time); None where that cannot be read."""
    def sample():
        with open("/proc/stat") as f:
            fields = [float(x) for x in f.readline().split()[1:]]
        idle = fields[3] + (fields[4] if len(fields) > 4 else 0.0)  # idle + iowait
        return sum(fields) - idle, sum(fields), time.process_time()

    try:
        busy0, total0, own0 = sample()
        time.sleep(seconds)
        busy1, total1, own1 = sample()
    except (OSError, ValueError, IndexError):
        return None
    if total1 <= total0:
        return None
    busy = (busy1 - busy0) / (total1 - total0) * (os.cpu_count() or 1)  # busy cores, this process included
    return max(0.0, busy - (own1 - own0) / seconds)


def choose_threads(requested: int) -> tuple[int, str]:
    """Torch intra-op threads for a run and the reason, for the log line.

    ``requested > 0`` is used as given. ``0`` (auto): torch's default (one per core), except that on a machine
    whose cores other processes keep busy it is the number of idle cores, at least 1: threads on taken cores
    wait on each other at every parallel op, which is many times slower than one thread
    (``benchmarks/thread_contention.py`` measures it).
    """
    if requested > 0:
        return requested, f"training.threads={requested}"
    default = torch.get_num_threads()
    if default == 1:
        return 1, "torch threads 1 (auto: torch's default here)"
    busy = busy_cores()
    if busy is None:
        return default, f"torch threads {default} (auto: torch's default; the machine's load is unknown)"
    idle = max(1, int((os.cpu_count() or 1) - busy + 0.5))
    if idle >= default:
        return default, f"torch threads {default} (auto: the cores are idle)"
    return idle, (f"torch threads {idle} (auto: other processes keep {busy:.1f} of {os.cpu_count()} cores busy; "
                  f"set training.threads to override)")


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


class Interrupted(KeyboardInterrupt):
    """Ctrl-C (SIGINT) or SIGTERM stopped a command. ``signum``: the signal; ``exit_code``: 128 + it (130, 143);
    ``checkpoint``: the checkpoint a training run wrote before stopping (None where none was written);
    ``trained``: whether its training had ended (the stop came in its final evaluation)."""

    def __init__(self, signum: int = signal.SIGINT, checkpoint=None, trained: bool = False) -> None:
        super().__init__()
        self.signum, self.checkpoint, self.trained = int(signum), checkpoint, trained

    @property
    def exit_code(self) -> int:
        return 128 + self.signum


def exit_code(err: KeyboardInterrupt) -> int:
    """The exit code of a command stopped by ``err``: 130 for Ctrl-C, 143 for SIGTERM."""
    return getattr(err, "exit_code", 128 + signal.SIGINT)


@contextlib.contextmanager
def signals_interrupt():
    """Inside the block SIGTERM raises :class:`Interrupted` as Ctrl-C raises ``KeyboardInterrupt``, so that either
    stop leaves what a command wrote so far (main thread only; the previous handler is restored after)."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return

    def handle(signum, frame):
        raise Interrupted(signum)

    previous = signal.signal(signal.SIGTERM, handle)
    try:
        yield
    finally:
        signal.signal(signal.SIGTERM, previous)


def duration(seconds: float) -> str:
    """``"40 s"``, ``"22 min"``, ``"3.4 h"``: a time to read at a glance."""
    if seconds < 90:
        return f"{seconds:.0f} s"
    if seconds < 90 * 60:
        return f"{seconds / 60:.0f} min"
    return f"{seconds / 3600:.1f} h"


class Estimate:
    """How long ``total`` units of work take at the rate measured so far, said once and again when the rate moves.

    :meth:`update` is called with the units done; the first call starts the measurement (called after a first
    batch, it leaves the start-up out). Once ``after`` units past it are done and at least ``shortest`` seconds
    are left, it writes ``"<what>: R <unit>s/s measured: about L more"`` (``unit`` singular; ``S s per <unit>``
    below one a second), then again each time the rate (since the start) differs from the one last said by more
    than ``factor``. ``extra``: seconds added to what is left (e.g. an evaluation after training); ``deadline``:
    the clock's time at which the work stops anyway (a time limit); ``clock()``: seconds (``time.monotonic``; a
    test gives its own); ``write(line)``: where it is said (stderr)."""

    def __init__(self, total: float, unit: str, what: str, after: float = 1, factor: float = 1.5, extra: float = 0.0,
                 clock=time.monotonic, write=None, deadline: float | None = None, shortest: float = 10.0) -> None:
        self.shortest = shortest  # seconds left below which nothing is said
        self.total, self.unit, self.what, self.after, self.factor, self.extra = total, unit, what, after, factor, extra
        self.deadline = deadline  # the clock's time at which the work stops anyway (a time limit), or None
        self.clock, self.write = clock, write or (lambda line: print(line, file=sys.stderr, flush=True))
        self.start = None  # (units, seconds) where the measurement starts
        self.said = None  # the rate last said

    def update(self, done: float, now: float | None = None) -> str | None:
        """Take ``done`` units at ``now`` (default ``clock()``); the line written, or None."""
        now = self.clock() if now is None else now
        if self.start is None:
            self.start = (done, now)
            return None
        units, seconds = done - self.start[0], now - self.start[1]
        if units < self.after or seconds <= 0 or done >= self.total:
            return None
        rate = units / seconds
        if self.said is not None and 1 / self.factor <= rate / self.said <= self.factor:
            return None
        left = (self.total - done) / rate
        if self.deadline is not None:
            left = max(0.0, min(left, self.deadline - now))
        left += self.extra
        if left < self.shortest:
            return None
        again = "" if self.said is None else " (the rate changed)"
        self.said = rate
        shown = f"{rate:,.0f}" if rate >= 100 else f"{rate:.3g}"
        speed = f"{shown} {self.unit}s/s" if rate >= 1 else f"{1 / rate:.3g} s per {self.unit}"
        line = f"{self.what}: {speed} measured{again}: about {duration(left)} more"
        self.write(line)
        return line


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
            raise Interrupted(signum)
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
                 resumed: bool = False, show_epsilon: bool = True) -> None:
        self.show_epsilon = show_epsilon  # eps on the bar (algorithms that explore by epsilon)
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
            self.bar.set_postfix(shown | ({"eps": f"{row['epsilon']:.2f}"} if self.show_epsilon else {}), refresh=False)

    def say(self, line: str) -> None:
        """``line`` on stderr, above the progress bar where one is shown."""
        if self.bar is not None:
            self.bar.write(line, file=sys.stderr)
        else:
            print(line, file=sys.stderr, flush=True)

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


class Stopwatch:
    """Seconds spent in named parts of a batch (``with watch("update/forward"): ...``), summed until :meth:`take`."""

    def __init__(self) -> None:
        self.seconds: dict[str, float] = defaultdict(float)

    @contextlib.contextmanager
    def __call__(self, name: str):
        start = time.perf_counter()
        try:
            yield
        finally:
            self.seconds[name] += time.perf_counter() - start

    def wrap(self, name: str, fn):
        """``fn`` timed under ``name`` at every call."""
        def timed(*args, **kwargs):
            with self(name):
                return fn(*args, **kwargs)
        return timed

    def time_module(self, name: str, module: torch.nn.Module) -> None:
        """Time every call of ``module`` under ``name`` (forward hooks)."""
        starts = []
        module.register_forward_pre_hook(lambda *_: starts.append(time.perf_counter()))
        module.register_forward_hook(lambda *_: self.seconds.__setitem__(
            name, self.seconds[name] + time.perf_counter() - starts.pop()))

    def take(self) -> dict[str, float]:
        out = dict(self.seconds)
        self.seconds.clear()
        return out
