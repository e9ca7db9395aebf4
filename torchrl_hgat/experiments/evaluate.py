"""The evaluation grid: each finished run's checkpoint evaluated at each epsilon, one JSON per case in
``<out>/evals/`` (as ``torchrl-hgat evaluate --out`` writes it); a case whose JSON exists is skipped."""
from __future__ import annotations

import json
import shlex
from pathlib import Path

from ..evaluation import evaluate_checkpoint as library_evaluate_checkpoint
from .launch import run_cli, run_pool
from .plan import Run


def eval_path(run: Run, out, epsilon: float) -> Path:
    return Path(out) / "evals" / f"{run.name}_eps{epsilon:g}.json"


def eval_argv(checkpoint, episodes: int, epsilon: float, seed: int, path) -> list[str]:
    """``torchrl-hgat evaluate`` arguments of one case."""
    return ["evaluate", "--checkpoint", str(checkpoint), "--episodes", str(episodes), "--epsilon", str(epsilon),
            "--seed", str(seed), "--out", str(path)]


def evaluate_checkpoint(checkpoint, episodes: int, epsilon: float, seed: int) -> dict:
    """What ``torchrl-hgat evaluate --checkpoint CHECKPOINT --episodes K --epsilon E --seed S`` writes:
    ``{"metrics": {name: {"mean", "std", "n"}}, "episodes", "seed", "checkpoint", "epsilon", "env", ...}``, computed
    in this process the same way (64 worlds at a time)."""
    result = library_evaluate_checkpoint(checkpoint, episodes, epsilon, seed)
    result["command"] = "torchrl-hgat " + " ".join(shlex.quote(a) for a in eval_argv(checkpoint, episodes, epsilon,
                                                                                     seed, "OUT"))
    return result


def evaluate_runs(runs: list[Run], out, epsilons, episodes: int, seed: int, workers: int) -> dict[str, str]:
    """Evaluate every run's ``checkpoint.pt`` at each of ``epsilons`` whose JSON is missing, ``workers``
    ``torchrl-hgat evaluate`` subprocesses at a time (0: in this process); returns ``{case: failure}``."""
    cases = [(run, eps, eval_path(run, out, eps)) for run in runs for eps in epsilons]
    pending = [(run, eps, path) for run, eps, path in cases if not path.exists()]
    print(f"evaluating {len(pending)} of {len(cases)} run/epsilon cases ({episodes} episodes each)", flush=True)

    def job(run: Run, eps: float, path: Path):
        checkpoint = run.folder(out) / "checkpoint.pt"

        def call() -> str | None:
            if workers:
                return run_cli(eval_argv(checkpoint, episodes, eps, seed, path), path.with_suffix(".log"))
            try:
                result = evaluate_checkpoint(checkpoint, episodes, eps, seed)
            except Exception as err:  # noqa: BLE001 - a failed case is reported, the others go on
                return f"{type(err).__name__}: {err}"
            path.parent.mkdir(parents=True, exist_ok=True)
            path.write_text(json.dumps(result, indent=2))
            return None

        return path.stem, "", call

    return run_pool([job(*case) for case in pending], workers, "evaluating")
