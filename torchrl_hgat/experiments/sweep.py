"""``torchrl-hgat sweep``: a grid over overrides × seeds, trained, evaluated, aggregated and ranked."""
from __future__ import annotations

import json
import time
from pathlib import Path

from ..config import Config
from .aggregate import aggregate, cell, write_results
from .evaluate import eval_path, evaluate_runs
from .launch import train_runs
from .plan import Run


def sweep(runs: list[Run], configs: dict[str, Config], out, episodes: int, epsilons, eval_seed: int, workers: int,
          rank: str, ascending: bool = False, command: str = "", points=None, backend: str = "local",
          ray_address: str | None = None) -> dict:
    """Train ``runs`` (``workers`` at a time, resumable; with ``backend="ray"`` as Ray actors on the cluster at
    ``ray_address``, :func:`~torchrl_hgat.experiments.launch.train_runs`), evaluate each finished one here at
    ``epsilons`` (``episodes`` episodes, seed ``eval_seed``), and write ``<out>/sweep.json``, ``sweep.md`` and the
    curves. With ``points`` (point names) only those points' runs train and evaluate; the table still holds every
    point, from the evaluations and histories ``out`` has (a sweep continued from a committed result folder).

    ``runs`` and ``configs`` as :func:`~torchrl_hgat.experiments.plan.sweep_plan` gives them. Returns the
    ``sweep.json`` content: ``{"command", "commands", "rank", "epsilons", "episodes", "eval_seed", "points",
    "failed", "paths"}`` (``command``: this call's; ``commands``: every call's that wrote ``out``'s sweep.json, in
    order, a repeat of the last left out; ``points`` as :func:`~torchrl_hgat.experiments.aggregate.aggregate`
    gives them, ``failed``: ``{run or evaluation: why}``).
    """
    from ..bookkeeping import versions

    start = time.time()
    out = Path(out)
    chosen = [run for run in runs if points is None or run.point in points]
    failed = train_runs(chosen, configs, out, workers, stale=lambda run: [eval_path(run, out, e) for e in epsilons],
                        backend=backend, ray_address=ray_address)
    done = [run for run in chosen if run.name not in failed]
    failed.update(evaluate_runs(done, out, epsilons, episodes, eval_seed, workers))
    commands = previous_commands(out)
    commands += [command] if commands[-1:] != [command] else []
    result = {"command": command, "commands": commands,
              "rank": {"metric": rank, "epsilon": epsilons[0], "ascending": ascending},
              "epsilons": list(epsilons), "episodes": episodes, "eval_seed": eval_seed,
              "points": aggregate(runs, out, epsilons, rank, ascending), "failed": failed, "versions": versions()}
    paths = write_results(result, out)
    result["paths"] = {k: str(p) for k, p in paths.items()}
    best = result["points"][0] if result["points"] and result["points"][0]["rank"] else None
    if best is not None:
        e = best["evaluations"][f"{epsilons[0]:g}"][rank]
        print(f"best at epsilon {epsilons[0]:g}: {best['point']} ({rank} {cell(e)})")
    print(f"sweep done in {time.time() - start:.0f} s: " + ", ".join(str(p) for p in paths.values()), flush=True)
    return result


def previous_commands(out: Path) -> list[str]:
    """The commands recorded in ``out/sweep.json`` (a sweep.json from before ``commands``: its ``command``)."""
    try:
        old = json.loads((Path(out) / "sweep.json").read_text())
    except (OSError, ValueError):
        return []
    return list(old.get("commands", [old["command"]] if old.get("command") else []))
