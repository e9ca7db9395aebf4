"""The launcher: train a plan's runs ``workers`` at a time, each ``python -m torchrl_hgat train`` with one thread
into ``<out>/runs/<name>/``; finished runs are skipped and interrupted ones resumed from their checkpoint."""
from __future__ import annotations

import json
import os
import subprocess
import sys
import threading
import time
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

from ..bookkeeping import Estimate, exit_code
from ..config import Config, ConfigError, last_wins, parse_overrides, to_dict
from ..train import time_limit_reached
from .plan import Run, override_key


def read_json(path: Path) -> dict | None:
    """The JSON at ``path``; None where it is missing or unreadable (a file being written)."""
    try:
        return json.loads(Path(path).read_text())
    except (OSError, ValueError):
        return None


def planned_frames(cfg: Config) -> int:
    """``training.total_frames`` rounded up to whole batches, as ``train`` runs it."""
    t = cfg.training
    return -(-t.total_frames // t.frames_per_batch) * t.frames_per_batch


def launch_config(run: Run, point: Config, out) -> Config:
    """``point``'s config with what the launcher adds to ``run`` (:meth:`Run.train_overrides`)."""
    return parse_overrides(run.train_overrides(out)[len(run.overrides):], base=point)


def _differences(trained: dict, planned: dict, skip: set) -> list[str]:
    """``section.field=planned (trained: old)`` for each field a resumed run could not change, but ``skip``'s
    (``(section, field)`` pairs)."""
    from ..train import RESUMABLE

    changed = []
    for section in ("env", "algo", "model", "training"):
        for key, value in planned[section].items():
            old = trained.get(section, {}).get(key, value)
            if (section, key) in RESUMABLE | skip:
                continue
            if json.loads(json.dumps(old)) != json.loads(json.dumps(value)):
                changed.append(f"{section}.{key}={value!r} (trained: {old!r})")
    return changed


def run_state(run: Run, cfg: Config, out, keep=()) -> tuple[str, int]:
    """``("finished", frames)`` (its ``summary.json`` shows the planned frames or the planned
    ``training.time_limit_minutes`` spent, not interrupted), ``("resume", frames)`` (a ``checkpoint.pt`` short of
    them) or ``("new", 0)``; raises :class:`ConfigError` where the folder holds a run trained with other settings
    than ``cfg`` (a full launch config, :func:`launch_config`), the ``keep`` fields (``"algo.eps_decay_frames"``,
    ...) aside: a run trained before keeps those of its first sitting."""
    from ..checkpoint import checkpoint_config, load_checkpoint

    folder = run.folder(out)
    summary = read_json(folder / "summary.json")
    if summary is not None and "config" in summary and not summary.get("interrupted") and "stopped" not in summary \
            and (summary["counters"]["frames"] >= planned_frames(cfg) or time_limit_reached(cfg, summary["counters"])):
        state, trained, frames = "finished", summary, summary["counters"]["frames"]
    elif (folder / "checkpoint.pt").exists():  # the config resume_config gives, and the frames done
        trained = load_checkpoint(folder / "checkpoint.pt")
        state, frames = "resume", trained["counters"]["frames"]
    else:
        return "new", 0
    skip = {tuple(k.split(".", 1)) for k in keep} | ({("training", "out_dir")} if state == "finished" else set())
    changed = _differences(to_dict(checkpoint_config(trained)), to_dict(cfg), skip)
    if changed:
        raise ConfigError(f"{folder} holds a run trained with other settings: {', '.join(changed)}; give another "
                          "--out or remove that folder")
    return state, frames


#: the command line of the package as a subprocess (``python -m torchrl_hgat``)
CLI = ("-m", "torchrl_hgat")


#: the subprocesses under way (:func:`run_python`), to which a stop is passed on; none starts while it is set
_CHILDREN: set[subprocess.Popen] = set()
_CHILDREN_LOCK = threading.Lock()
_STOPPING = threading.Event()


def stop_children(signum: int) -> None:
    """Pass a stop (``signal.SIGINT`` or ``SIGTERM``) on to every subprocess under way and wait for them to end (a
    training run writes its checkpoint first, so the same command later resumes it); none starts until the caller,
    its threads done, calls ``_STOPPING.clear()``."""
    with _CHILDREN_LOCK:
        _STOPPING.set()
        children = list(_CHILDREN)
    for child in children:
        if child.poll() is None:
            child.send_signal(signum)
    for child in children:
        child.wait()


def run_python(argv, log: Path) -> str | None:
    """``python ARGV`` (this interpreter; one thread; the ``torchrl_hgat`` this process runs first on its path, so a
    script run from anywhere launches the same tree), output appended to ``log``; the failure or None. It runs in
    its own session: a Ctrl-C at the terminal reaches it once, passed on by this process (:func:`stop_children`)."""
    log.parent.mkdir(parents=True, exist_ok=True)
    root = str(Path(__file__).resolve().parents[2])
    env = {**os.environ, "OMP_NUM_THREADS": "1",
           "PYTHONPATH": os.pathsep.join(p for p in (root, os.environ.get("PYTHONPATH")) if p)}
    with open(log, "a") as f:
        with _CHILDREN_LOCK:
            if _STOPPING.is_set():
                return "stopped before it started"
            child = subprocess.Popen([sys.executable, *argv], stdout=f, stderr=subprocess.STDOUT, env=env,
                                     start_new_session=True)
            _CHILDREN.add(child)
        try:
            code = child.wait()
        except KeyboardInterrupt as err:  # this thread is the main one: pass the stop on
            stop_children(exit_code(err) - 128)
            _STOPPING.clear()
            raise
        finally:
            with _CHILDREN_LOCK:
                _CHILDREN.discard(child)
    return None if code == 0 else f"exit code {code}; see {log}"


def _train_here(overrides: list[str], resume: Path | None) -> str | None:
    """``train`` in this process (the overrides as ``torchrl-hgat train`` takes them); the failure or None."""
    from ..train import resume_config, train

    try:
        train(parse_overrides(overrides, base=resume_config(resume) if resume else None))
    except Exception as err:  # noqa: BLE001 - a failed run is reported, the others go on
        return f"{type(err).__name__}: {err}"
    return None


def run_pool(jobs: list, workers: int, what: str) -> dict[str, str]:
    """Run ``jobs`` (``(name, label, call)``: ``call()`` returns its failure or None) ``workers`` at a time (0:
    one after the other in this thread, where Ctrl-C stops a training run gracefully), printing when each starts
    and ends, how many of how many and the time elapsed, and once the first ``workers`` are done how long the
    rest take at that rate (:class:`~torchrl_hgat.bookkeeping.Estimate`); returns ``{name: failure}``. A stop
    (Ctrl-C or SIGTERM) is passed on to the subprocesses under way, which are waited for; none starts after it."""
    start, lock, done, failed, stopping = time.time(), threading.Lock(), [0], {}, threading.Event()
    estimate = Estimate(len(jobs), "job", f"{what} {len(jobs)} jobs", after=max(1, min(workers, len(jobs))),
                        write=lambda line: print("  " + line, flush=True))
    estimate.update(0)

    def one(job) -> None:
        name, label, call = job
        print(f"  started {what} {name}{label}", flush=True)
        began = time.time()
        failure = call()
        with lock:
            if stopping.is_set():
                print(f"  stopped {what} {name} after {time.time() - began:.0f} s", flush=True)
                return
            done[0] += 1
            if failure:
                failed[name] = failure
            print(f"  [{done[0]}/{len(jobs)}] {'FAILED' if failure else 'finished'} {what} {name} in "
                  f"{time.time() - began:.0f} s ({time.time() - start:.0f} s elapsed)"
                  + (f": {failure}" if failure else ""), flush=True)
            estimate.update(done[0])

    if workers == 0:
        for job in jobs:
            one(job)
        return failed
    with ThreadPoolExecutor(workers) as pool:
        try:
            list(pool.map(one, jobs))
        except KeyboardInterrupt as err:
            stopping.set()
            stop_children(exit_code(err) - 128)
            pool.shutdown(cancel_futures=True)
            _STOPPING.clear()
            raise
    return failed


def launch_plan(run: Run, cfg: Config, out, keep=()) -> tuple[str, int, list[str]]:
    """How ``run`` trains now, the one decision of both launchers (here and on Ray): its state and frames
    (:func:`run_state`) and its ``torchrl-hgat train`` overrides (:meth:`Run.train_overrides`, each key once;
    where it resumes, ``training.resume=`` its checkpoint, its overrides of the ``keep`` fields left out). ``cfg``:
    its :func:`launch_config`."""
    state, frames = run_state(run, cfg, out, keep)
    overrides = last_wins(run.train_overrides(out))  # a recipe's items replaced by later ones: each key once
    if state == "resume":
        resume = (run.folder(out) / "checkpoint.pt").resolve()
        overrides = [o for o in overrides if override_key(o) not in keep] + [f"training.resume={resume}"]
    return state, frames, overrides


def resumed_label(state: str, frames: int, cfg: Config) -> str:
    """`` (resumed at F of P frames)`` for a run that resumes, else nothing."""
    return f" (resumed at {frames} of {planned_frames(cfg)} frames)" if state == "resume" else ""


def train_runs(runs: list[Run], configs: dict[str, Config], out, workers: int, stale=lambda run: (),
               keep=(), backend: str = "local", ray_address: str | None = None) -> dict[str, str]:
    """Train the runs that are not finished, ``workers`` subprocesses at a time (0: one after the other in this
    process), each run's evaluations (``stale(run)``: their paths) removed before it trains; returns
    ``{name: failure}``. Every run's state is read (and a conflicting folder refused) first (:func:`launch_plan`).
    A resumed run continues its checkpoint's ``keep`` fields (its overrides of them are left out). With
    ``backend="ray"`` each run is a Ray actor on the cluster at ``ray_address`` instead
    (:func:`~torchrl_hgat.experiments.ray_launch.train_on_ray`; ``workers`` is not used)."""
    launch = {run.name: launch_config(run, configs[run.point], out) for run in runs}
    plans = {run.name: launch_plan(run, launch[run.name], out, keep) for run in runs}
    pending = [run for run in runs if plans[run.name][0] != "finished"]
    print(f"training {len(pending)} of {len(runs)} runs ({sum(p[0] == 'resume' for p in plans.values())} resumed), "
          + (f"{max(workers, 1)} at a time" if backend == "local" else "one Ray actor each"), flush=True)
    if backend == "ray":
        from .ray_launch import train_on_ray

        return train_on_ray(pending, launch, plans, out, stale, keep, ray_address)

    def job(run: Run):
        state, frames, overrides = plans[run.name]
        resume = run.folder(out) / "checkpoint.pt" if state == "resume" else None

        def call() -> str | None:
            for path in stale(run):
                Path(path).unlink(missing_ok=True)
            if workers == 0:
                return _train_here(overrides, resume)
            return run_python([*CLI, "train", *overrides], run.folder(out) / "train.log")

        return run.name, resumed_label(state, frames, launch[run.name]), call

    return run_pool([job(run) for run in pending], workers, "training")
