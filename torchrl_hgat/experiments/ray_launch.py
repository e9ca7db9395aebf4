"""The Ray launcher (``--backend ray``): a plan's runs on the nodes of a Ray cluster, one Ray actor each.

Each run's actor holds the CPUs its config trains with (``training.threads``, 1 from the launchers) and one GPU
where ``training.device`` is CUDA while the run trains, and runs the same ``python -m torchrl_hgat train`` as the
local launcher on whichever node Ray gives it, from the same decision
(:func:`~torchrl_hgat.experiments.launch.launch_plan`): a finished run is skipped, an interrupted one resumed from
its checkpoint. Where the node sees the driver's ``--out`` (a shared filesystem: it finds the marker file the driver
writes there) the run writes its folder in place; elsewhere it trains in a scratch folder of the node, from the run
folder the driver sends where it resumes, and returns the folder's files, which the driver writes under ``--out``.
A run whose worker or node is lost goes back to the queue, resumed from its last checkpoint (the driver's copy
without a shared filesystem), at most ``RETRIES`` times; Ctrl-C (or SIGTERM) asks every run under way to stop with
its checkpoint written, waits for them and ends.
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
import threading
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
#: what a lost worker or node raises where a run's result is awaited
LOST_ERRORS = ("RayActorError", "WorkerCrashedError", "NodeDiedError", "LocalRayletDiedError", "ObjectLostError",
               "RayTaskError")
#: seconds between the driver's looks at the runs (for their starts, and a Ctrl-C)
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
        raise ConfigError(f"--backend ray trains each run on one Ray actor, which cannot hold Ray collector workers "
                          f"of its own (collector.backend=ray in {nested[0]}): give collector.backend=local, or "
                          f"--backend local with collector.ray_address=HEAD:6379")


def _die_with_parent():
    """The ``preexec_fn`` that has Linux kill the child with its parent (``PR_SET_PDEATHSIG``): a run dies with the
    worker that runs it, so a retry never trains beside it (None elsewhere)."""
    if not sys.platform.startswith("linux"):
        return None
    prctl = ctypes.CDLL(None, use_errno=True).prctl  # looked up here: the child only calls it
    return lambda: prctl(1, signal.SIGKILL)  # 1: PR_SET_PDEATHSIG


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


def check_room(cluster: dict, configs: dict[str, Config]) -> None:
    """Refuse runs that ask for more CPUs or GPUs than ``cluster`` (``ray.cluster_resources()``) has in all, in one
    :class:`ConfigError` line, rather than wait for them forever."""
    for name, cfg in configs.items():
        need = resources(cfg)
        for key, label in (("num_cpus", "CPU"), ("num_gpus", "GPU")):
            if need[key] > cluster.get(label, 0):
                raise ConfigError(f"run {name} asks for {need[key]} {label}{'s' * (need[key] != 1)}; the Ray cluster "
                                  f"has {cluster.get(label, 0):g}: start a node with them (ray start --num-cpus=N "
                                  f"--num-gpus=G) or change the run")


class _Runner:
    """One run's trainer, a Ray actor that holds the run's CPUs (and GPU) while it lives and makes no Ray call
    while the run trains (a task blocked in one would lend its CPUs to another run): :meth:`train` trains, and
    :meth:`stop` (served beside it) asks the run to stop with its checkpoint."""

    def __init__(self) -> None:
        self.child, self.stopped, self.lock = None, False, threading.Lock()

    def node(self) -> str:
        """The host this runner runs on (answered once it holds its resources)."""
        return socket.gethostname()

    def stop(self) -> None:
        """SIGTERM to the run, on which it writes its checkpoint and ends; a run not begun will not begin."""
        with self.lock:
            self.stopped = True
            if self.child is not None and self.child.poll() is None:
                self.child.send_signal(signal.SIGTERM)

    def train(self, overrides: list[str], folder: str, marker: str, sent: dict[str, bytes]) -> dict:
        """Train the run of ``overrides`` (``python -m torchrl_hgat train``: this interpreter, one thread, in its
        own session, killed with this process). ``folder``: its folder on the driver; ``marker``: a file the driver
        wrote beside it, found where this node shares the driver's filesystem; ``sent``: the driver's run folder
        (``{relative path: bytes}``), trained on in a scratch folder where this node does not share it. Returns
        ``{"node", "code", "seconds", "files"}`` (``code``: the exit code, negative: killed by that signal, None:
        stopped before it began; ``files``: the run folder's, where it trained in a scratch folder)."""
        began, here, shared = time.time(), Path(folder), Path(marker).exists()
        if not shared:
            here = Path(tempfile.gettempdir()) / "torchrl-hgat-ray" / hashlib.sha1(folder.encode()).hexdigest()[:16]
            shutil.rmtree(here, ignore_errors=True)
            for rel, data in sent.items():
                (here / rel).parent.mkdir(parents=True, exist_ok=True)
                (here / rel).write_bytes(data)
            _relocate(here, folder, str(here))
            overrides = _moved(overrides, here)
        here.mkdir(parents=True, exist_ok=True)
        root = str(Path(__file__).resolve().parents[2])
        env = {**os.environ, "OMP_NUM_THREADS": "1",
               "PYTHONPATH": os.pathsep.join(p for p in (root, os.environ.get("PYTHONPATH")) if p)}
        code = None
        with open(here / "train.log", "a") as log:
            with self.lock:
                if not self.stopped:
                    self.child = subprocess.Popen([sys.executable, *CLI, "train", *overrides], stdout=log,
                                                  stderr=subprocess.STDOUT, env=env, start_new_session=True,
                                                  preexec_fn=_die_with_parent())
            if self.child is not None:
                code = self.child.wait()
        files = None
        if not shared:
            _relocate(here, str(here), folder)
            files = _folder_files(here)
            shutil.rmtree(here, ignore_errors=True)
        return {"node": socket.gethostname(), "code": code, "seconds": time.time() - began, "files": files}


def train_on_ray(runs: list[Run], launch: dict[str, Config], plans: dict, out, stale=lambda run: (), keep=(),
                 address: str | None = None, retries: int = RETRIES, shared: bool = True) -> dict[str, str]:
    """Train ``runs`` (unfinished), each on a Ray actor of its resources (:func:`resources`); returns
    ``{name: failure}``.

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
    runner = ray.remote(_Runner)
    crashes = tuple(getattr(ray.exceptions, name) for name in LOST_ERRORS)
    todo, starts, labels, failed, begin, done = {}, {}, {}, {}, time.time(), [0]  # todo: {train ref: (run, try, actor)}

    def submit(run: Run, attempt: int, state: str, frames: int, overrides: list[str]) -> None:
        labels[run.name] = resumed_label(state, frames, launch[run.name])
        sent = ray.put(_folder_files(run.folder(out)) if state == "resume" else {})
        actor = runner.options(**resources(launch[run.name]), max_concurrency=2, max_restarts=0).remote()
        starts[actor.node.remote()] = run
        ref = actor.train.remote(overrides, str(run.folder(out).resolve()), str(marker.resolve()), sent)
        todo[ref] = (run, attempt, actor)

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
        state, frames, overrides = launch_plan(run, launch[run.name], out, keep)
        again = f"from its checkpoint at {frames} frames" if state == "resume" else "from the start"
        print(f"  lost training {run.name} ({why}): queued again {again} (retry {attempt + 1} of {retries})",
              flush=True)
        submit(run, attempt + 1, state, frames, overrides)

    def result_of(ref) -> dict:
        """The run's result, its files written under ``out`` (the actor ended); raises what its loss raised."""
        run, _, actor = todo.pop(ref)
        try:
            result = ray.get(ref)
        finally:
            ray.kill(actor)
        for rel, data in (result["files"] or {}).items():
            path = run.folder(out) / rel
            path.parent.mkdir(parents=True, exist_ok=True)
            path.write_bytes(data)
        return result

    def collect(ref) -> None:
        run, attempt, _ = todo[ref]
        try:
            result = result_of(ref)
        except crashes as err:
            return lost(run, attempt, type(err).__name__)
        code, log = result["code"], run.folder(out) / "train.log"
        if code is not None and code < 0:  # its train process was killed
            return lost(run, attempt, f"killed by signal {-code} on {result['node']}")
        ended(run, None if code == 0 else f"exit code {code}; see {log}", result)

    def report(ref) -> None:
        run = starts.pop(ref)
        try:
            node = ray.get(ref)
        except crashes:  # lost before it began: its train call says so
            return
        print(f"  started training {run.name}{labels[run.name]} on {node}", flush=True)

    def stop() -> None:  # every run under way writes its checkpoint; the queued ones are dropped
        for ref in ray.wait(list(starts), num_returns=len(starts), timeout=0)[0] if starts else []:
            report(ref)
        waiting = {run.name for run in starts.values()}
        for ref, (run, _, actor) in list(todo.items()):
            if run.name not in waiting:
                actor.stop.remote()
            else:
                ray.kill(actor)
                del todo[ref]
        print(f"  stopping {len(todo)} runs: each writes its checkpoint, the same command resumes them", flush=True)
        ready, _ = ray.wait(list(todo), num_returns=len(todo), timeout=STOP_WAIT_S) if todo else ([], [])
        for ref in ready:
            run = todo[ref][0]
            try:
                result = result_of(ref)
            except ray.exceptions.RayError:
                continue
            if result["code"] is not None:
                print(f"  stopped training {run.name} on {result['node']}", flush=True)

    try:
        check_room(ray.cluster_resources(), {run.name: launch[run.name] for run in runs})
        for run in runs:
            for path in stale(run):
                Path(path).unlink(missing_ok=True)
            submit(run, 0, *plans[run.name])
        try:
            while todo:
                ready, _ = ray.wait([*starts, *todo], num_returns=1, timeout=POLL_S)
                for ref in ready:
                    (report if ref in starts else collect)(ref)
        except KeyboardInterrupt:
            stop()
            raise
    finally:
        marker.unlink(missing_ok=True)
        for _, _, actor in todo.values():
            ray.kill(actor)
        if started:
            ray.shutdown()
    return failed
