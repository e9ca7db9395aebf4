"""The Ray launcher (``--backend ray``): a plan's runs as Ray tasks on the nodes of a cluster.

Each run is one task that asks for the CPUs its config trains with (``training.threads``, 1 from the launchers)
and one GPU where ``training.device`` is CUDA, and runs the same ``python -m torchrl_hgat train`` as the local
launcher on whichever node Ray gives it, from the same decision (:func:`~torchrl_hgat.experiments.launch.launch_plan`):
a finished run is skipped, an interrupted one resumed from its checkpoint. Where the node sees the driver's
``--out`` (a shared filesystem: it finds the marker file the driver writes there) the run writes its folder in
place; elsewhere it trains in a scratch folder of the node, from the run folder the driver sends where it resumes,
and returns the folder's files, which the driver writes under ``--out``. A run whose worker or node is lost goes
back to the queue, resumed from its last checkpoint (the driver's copy without a shared filesystem), at most
``RETRIES`` times; Ctrl-C (or SIGTERM) asks every run under way to stop with its checkpoint written, waits for them
and ends.
"""
from __future__ import annotations

import ctypes
import hashlib
import logging
import os
import shutil
import signal
import socket
import subprocess
import sys
import tempfile
import time
import uuid
from pathlib import Path

from ..config import Config, ConfigError
from ..train import import_ray
from .launch import CLI, launch_plan, resumed_label
from .plan import Run, override_key

#: times a run lost with its worker or node goes back to the queue
RETRIES = 3
#: seconds a stop waits for the runs under way to write their checkpoints
STOP_WAIT_S = 600
#: what a lost worker or node raises where its task's result is awaited
LOST_ERRORS = ("WorkerCrashedError", "NodeDiedError", "LocalRayletDiedError", "ObjectLostError", "RayTaskError")
#: seconds between a task's looks at the driver's board (whether to stop)
POLL_S = 1.0


def check_backend(backend: str, address: str | None) -> None:
    """Refuse ``--ray-address`` without ``--backend ray``, and ``--backend ray`` without ray installed, in one
    :class:`ConfigError` line."""
    import importlib.util

    if address is not None and backend != "ray":
        raise ConfigError(f"--ray-address goes with --backend ray, got --backend {backend}")
    if backend == "ray" and importlib.util.find_spec("ray") is None:
        raise ConfigError('--backend ray needs ray, an optional extra: pip install -e ".[ray]"')


def resources(cfg: Config) -> dict:
    """The Ray resources of a run of launch config ``cfg``: ``{"num_cpus": training.threads (at least 1),
    "num_gpus": 1 where training.device is CUDA, else 0}``."""
    import torch

    return {"num_cpus": max(1, cfg.training.threads),
            "num_gpus": 1 if torch.device(cfg.training.device).type == "cuda" else 0}


def check_nesting(configs: dict[str, Config]) -> None:
    """Refuse runs that collect on Ray themselves (``collector.backend=ray``), in one :class:`ConfigError` line."""
    nested = [name for name, cfg in configs.items() if cfg.collector.backend == "ray"]
    if nested:
        raise ConfigError(f"--backend ray trains each run as one Ray task, which cannot hold Ray collector workers "
                          f"of its own (collector.backend=ray in {nested[0]}): give collector.backend=local, or "
                          f"--backend local with collector.ray_address=HEAD:6379")


class _Board:
    """The driver's notice board, a Ray actor: the tasks post where their run started, and read whether to stop."""

    def __init__(self) -> None:
        self.started, self.stop = [], False

    def post(self, name: str, node: str) -> None:
        self.started.append((name, node))

    def take(self) -> list[tuple[str, str]]:
        started, self.started = self.started, []
        return started

    def set_stop(self) -> None:
        self.stop = True

    def stopping(self) -> bool:
        return self.stop


def _die_with_parent():
    """A ``preexec_fn`` that has Linux kill the child with its parent (``PR_SET_PDEATHSIG``): a run dies with the
    worker that runs it, so a retry never trains beside it (None elsewhere)."""
    if not sys.platform.startswith("linux"):
        return None
    prctl = ctypes.CDLL(None, use_errno=True).prctl  # looked up here: the child only calls it
    return lambda: prctl(1, signal.SIGKILL)  # 1: PR_SET_PDEATHSIG


def _stopping(board) -> bool:
    ray = import_ray()
    try:
        return ray.get(board.stopping.remote(), timeout=30)
    except ray.exceptions.GetTimeoutError:
        return False
    except ray.exceptions.RayError:  # the driver is gone
        return True


def _run_train(overrides: list[str], log: Path, board) -> int:
    """``python -m torchrl_hgat train OVERRIDES`` (this interpreter, one thread, in its own session, killed with
    this process), output appended to ``log``; a stop on ``board`` (or this task cancelled) is passed on as SIGTERM,
    on which the run writes its checkpoint. Returns the exit code (negative: killed by that signal)."""
    root = str(Path(__file__).resolve().parents[2])
    env = {**os.environ, "OMP_NUM_THREADS": "1",
           "PYTHONPATH": os.pathsep.join(p for p in (root, os.environ.get("PYTHONPATH")) if p)}
    with open(log, "a") as f:
        child = subprocess.Popen([sys.executable, *CLI, "train", *overrides], stdout=f, stderr=subprocess.STDOUT,
                                 env=env, start_new_session=True, preexec_fn=_die_with_parent())
        try:
            while True:
                try:
                    return child.wait(timeout=POLL_S)
                except subprocess.TimeoutExpired:
                    if _stopping(board):
                        child.send_signal(signal.SIGTERM)
                        return child.wait()
        except BaseException:  # ray.cancel raises KeyboardInterrupt here
            if child.poll() is None:
                child.send_signal(signal.SIGTERM)
                child.wait()
            raise


def _moved(overrides: list[str], folder: Path) -> list[str]:
    """``overrides`` with the run's folder (and checkpoint, where it resumes) moved to ``folder``."""
    moved = {"training.out_dir": f"training.out_dir={folder}",
             "training.resume": f"training.resume={folder / 'checkpoint.pt'}"}
    return [moved.get(override_key(o), o) for o in overrides]


def _folder_files(folder: Path) -> dict[str, bytes]:
    """``{path relative to folder: bytes}`` of every file under ``folder`` (none where it does not exist)."""
    return {str(p.relative_to(folder)): p.read_bytes() for p in sorted(folder.rglob("*")) if p.is_file()}


def _relocate(here: Path, old: str, new: str) -> None:
    """Have the run folder ``here`` name folder ``new`` where it names ``old``: its checkpoints'
    ``training.out_dir`` (a run resumes only into the folder it was trained in) and its summary's and logs' paths."""
    from ..checkpoint import load_checkpoint, save_checkpoint

    for path in here.glob("*.pt"):
        try:
            state = load_checkpoint(path)
        except ValueError:  # not a checkpoint
            continue
        state["config"]["training"]["out_dir"] = new
        save_checkpoint(path, state)
    for path in [p for pattern in ("*.json", "*.jsonl", "*.log") for p in here.glob(pattern)]:
        path.write_bytes(path.read_bytes().replace(old.encode(), new.encode()))


def _train_task(name: str, overrides: list[str], folder: str, marker: str, sent: list, board) -> dict:
    """Train run ``name`` on this node (a Ray task). ``folder``: its folder on the driver; ``marker``: a file the
    driver wrote beside it, found where this node shares the driver's filesystem; ``sent``: ``[ObjectRef]`` of the
    driver's run folder (``{relative path: bytes}``), fetched only where this node does not share it. Returns
    ``{"node", "code", "seconds", "files"}`` (``files``: the run folder's, where it trained in a scratch folder)."""
    ray = import_ray()
    node, began = socket.gethostname(), time.time()
    here = Path(folder)
    shared = Path(marker).exists()
    if not shared:
        here = Path(tempfile.gettempdir()) / "torchrl-hgat-ray" / hashlib.sha1(folder.encode()).hexdigest()[:16]
        shutil.rmtree(here, ignore_errors=True)
        for rel, data in ray.get(sent[0]).items():
            (here / rel).parent.mkdir(parents=True, exist_ok=True)
            (here / rel).write_bytes(data)
        _relocate(here, folder, str(here))
        overrides = _moved(overrides, here)
    here.mkdir(parents=True, exist_ok=True)
    board.post.remote(name, node)
    if _stopping(board):
        return {"node": node, "code": None, "seconds": 0.0, "files": None}
    code = _run_train(overrides, here / "train.log", board)
    files = None
    if not shared:
        _relocate(here, str(here), folder)
        files = _folder_files(here)
        shutil.rmtree(here, ignore_errors=True)
    return {"node": node, "code": code, "seconds": time.time() - began, "files": files}


def train_on_ray(runs: list[Run], launch: dict[str, Config], plans: dict, out, stale=lambda run: (), keep=(),
                 address: str | None = None, retries: int = RETRIES, shared: bool = True) -> dict[str, str]:
    """Train ``runs`` (unfinished) as Ray tasks; returns ``{name: failure}``.

    ``launch``: each run's launch config, ``plans``: each run's :func:`launch_plan`. ``address``: the cluster's
    (``HEAD:6379``); None: a Ray already started in this process, else a new local instance (or ``RAY_ADDRESS``'s).
    ``shared=False`` has every node train in a scratch folder as if it did not see ``out``. Each run's
    evaluations (``stale(run)``) are removed when it is queued; one line is printed when a run starts (with its
    node), finishes, fails or is lost."""
    ray = import_ray()
    check_nesting({run.name: launch[run.name] for run in runs})
    out = Path(out)
    if not runs:
        return {}
    started = not ray.is_initialized()
    if started:
        ray.init(address=address, include_dashboard=False, logging_level=logging.ERROR, log_to_driver=False)
    out.mkdir(parents=True, exist_ok=True)
    marker = out / f".ray-launch-{uuid.uuid4().hex}"
    if shared:
        marker.write_text("the Ray launcher's marker: a node that sees this file writes its runs here\n")
    board = ray.remote(num_cpus=0)(_Board).remote()
    task = ray.remote(_train_task)
    crashes = tuple(getattr(ray.exceptions, name) for name in LOST_ERRORS)
    todo, labels, running, failed, begin, done = {}, {}, set(), {}, time.time(), [0]

    def submit(run: Run, attempt: int, state: str, frames: int, overrides: list[str]) -> None:
        labels[run.name] = resumed_label(state, frames, launch[run.name])
        sent = [ray.put(_folder_files(run.folder(out)) if state == "resume" else {})]
        ref = task.options(**resources(launch[run.name]), max_retries=0, name=f"train {run.name}").remote(
            run.name, overrides, str(run.folder(out).resolve()), str(marker.resolve()), sent, board)
        todo[ref] = (run, attempt)

    def ended(run: Run, failure: str | None, result: dict | None) -> None:
        done[0] += 1
        where = f" on {result['node']} in {result['seconds']:.0f} s" if result else ""
        if failure:
            failed[run.name] = failure
        print(f"  [{done[0]}/{len(runs)}] {'FAILED' if failure else 'finished'} training {run.name}{where} "
              f"({time.time() - begin:.0f} s elapsed)" + (f": {failure}" if failure else ""), flush=True)

    def lost(run: Run, attempt: int, why: str) -> None:
        if attempt >= retries:
            return ended(run, f"lost {attempt + 1} times, last: {why}", None)
        running.discard(run.name)
        state, frames, overrides = launch_plan(run, launch[run.name], out, keep)
        again = f"from its checkpoint at {frames} frames" if state == "resume" else "from the start"
        print(f"  lost training {run.name} ({why}): queued again {again} (retry {attempt + 1} of {retries})",
              flush=True)
        submit(run, attempt + 1, state, frames, overrides)

    def write(run: Run, result: dict) -> None:
        for rel, data in (result["files"] or {}).items():
            path = run.folder(out) / rel
            path.parent.mkdir(parents=True, exist_ok=True)
            path.write_bytes(data)

    def collect(ref) -> None:
        run, attempt = todo.pop(ref)
        try:
            result = ray.get(ref)
        except crashes as err:
            return lost(run, attempt, type(err).__name__)
        write(run, result)
        code, log = result["code"], run.folder(out) / "train.log"
        if code is not None and code < 0:  # its train process was killed
            return lost(run, attempt, f"killed by signal {-code} on {result['node']}")
        ended(run, None if code == 0 else f"exit code {code}; see {log}", result)

    def stop() -> None:  # every run under way writes its checkpoint; the queued ones are cancelled
        board.set_stop.remote()
        report_starts()
        for ref in [ref for ref, (run, _) in todo.items() if run.name not in running]:
            ray.cancel(ref)
            del todo[ref]
        print(f"  stopping {len(todo)} runs: each writes its checkpoint, the same command resumes them", flush=True)
        ready, _ = ray.wait(list(todo), num_returns=len(todo), timeout=STOP_WAIT_S) if todo else ([], [])
        for ref in ready:
            run, _ = todo.pop(ref)
            try:
                result = ray.get(ref)
            except ray.exceptions.RayError:
                continue
            write(run, result)
            if result["code"] is not None:
                print(f"  stopped training {run.name} on {result['node']}", flush=True)
        for ref in todo:
            ray.cancel(ref, force=True)

    def report_starts() -> None:
        for name, node in ray.get(board.take.remote()):
            running.add(name)
            print(f"  started training {name}{labels[name]} on {node}", flush=True)

    try:
        for run in runs:
            for path in stale(run):
                Path(path).unlink(missing_ok=True)
            submit(run, 0, *plans[run.name])
        try:
            while todo:
                ready, _ = ray.wait(list(todo), num_returns=1, timeout=POLL_S)
                report_starts()
                for ref in ready:
                    collect(ref)
        except KeyboardInterrupt:
            stop()
            raise
    finally:
        marker.unlink(missing_ok=True)
        ray.kill(board)
        if started:
            ray.shutdown()
    return failed
