"""The evaluation grid: cases, each a run's checkpoint at an epsilon in its env (changed by env overrides), one JSON
per case at the case's path (as ``torchrl-hgat evaluate --out`` writes it); a case whose JSON exists is skipped.
The sweep's cases are every run at each epsilon, ``<out>/evals/<name>_eps<E>.json``."""
from __future__ import annotations

import json
import shlex
from dataclasses import dataclass
from pathlib import Path

from ..evaluation import evaluate_checkpoint as library_evaluate_checkpoint
from .launch import CLI, run_pool, run_python
from .plan import Run


@dataclass(frozen=True)
class Case:
    """One evaluation: ``checkpoint`` at ``epsilon``, in its env changed by ``env`` (``env.k=v`` items, e.g.
    ``("env.n_uavs=40",)``), written to ``path``."""

    checkpoint: Path
    epsilon: float
    path: Path
    env: tuple[str, ...] = ()


def eval_path(run: Run, out, epsilon: float) -> Path:
    """The sweep's JSON of ``run`` at ``epsilon``."""
    return Path(out) / "evals" / f"{run.name}_eps{epsilon:g}.json"


def eval_argv(checkpoint, episodes: int, epsilon: float, seed: int, path, env=()) -> list[str]:
    """``torchrl-hgat evaluate`` arguments of one case (those an evaluator's ``command`` takes)."""
    return ["--checkpoint", str(checkpoint), "--episodes", str(episodes), "--epsilon", str(epsilon), "--seed",
            str(seed), "--out", str(path), *env]


def evaluate_checkpoint(checkpoint, episodes: int, epsilon: float, seed: int, env_overrides=()) -> dict:
    """What ``torchrl-hgat evaluate --checkpoint CHECKPOINT --episodes K --epsilon E --seed S [ENV_OVERRIDES]``
    writes: ``{"metrics": {name: {"mean", "std", "n"}}, "episodes", "seed", "checkpoint", "epsilon", "env", ...}``,
    computed in this process the same way (64 worlds at a time)."""
    result = library_evaluate_checkpoint(checkpoint, episodes, epsilon, seed, env_overrides=list(env_overrides))
    argv = ["evaluate", *eval_argv(checkpoint, episodes, epsilon, seed, "OUT", env_overrides)]
    result["command"] = "torchrl-hgat " + " ".join(shlex.quote(a) for a in argv)
    return result


def evaluate_cases(cases: list[Case], episodes: int, seed: int, workers: int, what: str = "run/epsilon",
                   evaluator=evaluate_checkpoint, command=(*CLI, "evaluate")) -> dict[str, str]:
    """Evaluate each of ``cases`` whose JSON is missing over ``episodes`` episodes (seed ``seed``): ``workers``
    subprocesses ``python COMMAND --checkpoint ... --out PATH [ENV]`` at a time (:func:`eval_argv`'s arguments;
    each writes the JSON, its output in ``PATH`` with ``.log``), or with ``workers=0`` in this process,
    ``evaluator(checkpoint, episodes, epsilon, seed, env_overrides=ENV)`` giving the JSON. The defaults are
    ``torchrl-hgat evaluate`` and :func:`evaluate_checkpoint`; returns ``{case (its JSON's stem): failure}`` (a
    missing checkpoint fails its cases at once)."""
    pending = [case for case in cases if not case.path.exists()]
    print(f"evaluating {len(pending)} of {len(cases)} {what} cases ({episodes} episodes each)", flush=True)

    def job(case: Case):
        def call() -> str | None:
            if not case.checkpoint.exists():
                return f"no checkpoint {case.checkpoint}"
            if workers:
                return run_python([*command, *eval_argv(case.checkpoint, episodes, case.epsilon, seed, case.path,
                                                        case.env)], case.path.with_suffix(".log"))
            try:
                result = evaluator(case.checkpoint, episodes, case.epsilon, seed, env_overrides=case.env)
            except Exception as err:  # noqa: BLE001 - a failed case is reported, the others go on
                return f"{type(err).__name__}: {err}"
            case.path.parent.mkdir(parents=True, exist_ok=True)
            case.path.write_text(json.dumps(result, indent=2))
            return None

        return case.path.stem, "", call

    return run_pool([job(case) for case in pending], workers, "evaluating")


def evaluate_runs(runs: list[Run], out, epsilons, episodes: int, seed: int, workers: int) -> dict[str, str]:
    """The sweep's grid: every run's ``checkpoint.pt`` at each of ``epsilons`` (:func:`eval_path`), through
    :func:`evaluate_cases`; returns ``{case: failure}``."""
    cases = [Case(run.folder(out) / "checkpoint.pt", eps, eval_path(run, out, eps)) for run in runs for eps in epsilons]
    return evaluate_cases(cases, episodes, seed, workers)
