"""What the benchmarks share: the machine block every result records, the recorded command, the worlds at constant
density (UAV recon, predator–prey, VMAS discovery), the timers and the JSON writer.

Every maintained benchmark runs from the repository root as ``python -m benchmarks.NAME`` and imports this module
as ``from benchmarks.common import machine``.
"""
from __future__ import annotations

import json
import math
import os
import shlex
import time
from importlib.metadata import PackageNotFoundError, version
from pathlib import Path

import torch

from torchrl_hgat.bookkeeping import busy_cores, cpu_model, versions

ROOT = Path(__file__).resolve().parents[1]
RESULTS = ROOT / "benchmarks" / "results"


# ----------------------------------------------------------------------------------------------- bookkeeping
def machine(packages: tuple[str, ...] = ()) -> dict:
    """The machine block of a result: ``cpu`` (lscpu's model name), ``cores``, ``load_average`` (1, 5 and 15
    minutes), ``busy_cores`` (the cores other processes kept busy over a quarter second; None off Linux),
    ``torch_threads``, and the versions of python, torch, torchrl, tensordict and each of ``packages`` (None where
    it is not installed). Call it after setting torch's threads."""
    found = versions()
    block = {"cpu": cpu_model(), "cores": os.cpu_count(), "load_average": load_average(),
             "busy_cores": None if (busy := busy_cores()) is None else round(busy, 2),
             "torch_threads": torch.get_num_threads(),
             **{name: found[name] for name in ("python", "torch", "torchrl", "tensordict")}}
    for name in packages:
        try:
            block[name] = version(name)
        except PackageNotFoundError:
            block[name] = None
    return block


def load_average() -> list[float] | None:
    """The 1-, 5- and 15-minute load averages, rounded to 0.01 (None where the OS has none)."""
    return [round(x, 2) for x in os.getloadavg()] if hasattr(os, "getloadavg") else None


def at_end(block: dict) -> dict:
    """``block`` (a :func:`machine` block) with ``load_average_end``: the load when the benchmark finished."""
    return {**block, "load_average_end": load_average()}


def command(name: str, argv: list[str]) -> str:
    """The command line that reruns benchmark ``name`` with ``argv``, from the repository root."""
    return shlex.join(["python", "-m", f"benchmarks.{name}", *map(str, argv)])


def write_json(path: Path, data: dict) -> Path:
    """Write ``data`` to ``path`` (its folder made), indented; a set as a sorted list, any other value JSON cannot
    hold as its ``str``; returns ``path``."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(json.dumps(data, indent=2, default=lambda x: sorted(x) if isinstance(x, (set, frozenset)) else str(x))
                    + "\n")
    return path


# ----------------------------------------------------------------------------------------------------- worlds
def uav_world(n: int) -> list[str]:
    """UAV recon at ``n`` UAVs and the paper's density: 6n PoIs, area side ``200·sqrt(n/20)``."""
    return [f"env.n_uavs={n}", f"env.n_pois={6 * n}", f"env.area_size={200.0 * math.sqrt(n / 20):.4f}"]


def predator_prey_world(n: int) -> list[str]:
    """Predator–prey n v n at the paper's density: area side ``100·sqrt(n/5)``."""
    return [f"env.n_predators={n}", f"env.n_prey={n}", f"env.area_size={100.0 * math.sqrt(n / 5):.1f}"]


def vmas_discovery_world(n: int) -> list[str]:
    """VMAS discovery at ``n`` agents and VMAS's default density (7 targets and a unit half-side per 5 agents), one
    world (``env.num_envs=1``)."""
    semi = math.sqrt(n / 5)
    return ["env=vmas", "env.scenario=discovery", f"env.n_agents={n}", f"env.n_targets={round(7 * n / 5)}",
            "env.num_envs=1", f"env.kwargs=x_semidim={semi:.4f},y_semidim={semi:.4f}"]


# ----------------------------------------------------------------------------------------------------- timers
def update_seconds(algorithm, loss, data, group: str, batch: int, updates: int, warmup: int = 2) -> list[float]:
    """CPU seconds of each of ``updates`` gradient updates of ``loss`` (forwards, backward, the algorithm's
    optimizer) on ``batch`` transitions drawn from ``data`` (seeded), after ``warmup`` untimed ones."""
    optimizer = algorithm.make_optimizer(algorithm.train_parameters(loss))
    gen, times = torch.Generator().manual_seed(0), []
    for i in range(updates + warmup):
        sample = algorithm.process_batch(data[torch.randint(0, data.shape[0], (batch,), generator=gen)], [group])
        start = time.process_time()
        total = sum(v for k, v in loss(sample).items() if k.startswith("loss_"))
        optimizer.zero_grad()
        total.backward()
        optimizer.step()
        if i >= warmup:
            times.append(time.process_time() - start)
    return times


def timed_run(step, min_time: float) -> dict:
    """Call ``step()`` for at least ``min_time`` wall seconds and 3 calls: ``steps``, ``seconds``,
    ``cpu_seconds`` (this process's, ``time.process_time``), ``steps_per_s`` and ``steps_per_cpu_s``."""
    n, t0, c0 = 0, time.perf_counter(), time.process_time()
    while True:
        step()
        n += 1
        dt = time.perf_counter() - t0
        if n >= 3 and dt >= min_time:
            cpu = time.process_time() - c0
            return {"steps": n, "seconds": dt, "cpu_seconds": cpu, "steps_per_s": n / dt, "steps_per_cpu_s": n / cpu}


def interleaved(steppers: dict, min_time: float, reps: int, warmup: int = 3) -> dict[str, list[dict]]:
    """``{name: [timed_run, ...]}`` over ``reps`` rounds; every round times each stepper once, in turn, so that
    they meet the machine's load (it may be shared) alike."""
    for step in steppers.values():
        for _ in range(warmup):
            step()
    runs = {name: [] for name in steppers}
    for _ in range(reps):
        for name, step in steppers.items():
            runs[name].append(timed_run(step, min_time))
    return runs
