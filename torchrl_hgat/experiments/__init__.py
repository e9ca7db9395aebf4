"""Experiments: a plan of named runs, a launcher that trains them k at a time and resumes, an evaluation grid
(cases: a checkpoint at an epsilon, env overrides, a JSON path) and an aggregator to JSON, markdown and PNGs;
``torchrl-hgat sweep`` is a grid plan on them, ``plans.PLANS`` names the sweeps that reproduce the committed
results, and ``torchrl-hgat reproduce`` and ``benchmarks/vmas_baselines.py`` are plans on them too
(docs/experiments.md).

A sweep writes ``<out>/runs/<name>/`` (each run's ``torchrl-hgat train`` folder), ``<out>/evals/<name>_eps<E>.json``
(each evaluation), ``<out>/sweep.json``, ``sweep.md``, ``curves_frames.png``, ``curves_seconds.png``.
"""
from .aggregate import aggregate, mean_history, write_results
from .evaluate import Case, evaluate_cases, evaluate_checkpoint, evaluate_runs
from .launch import run_state, train_runs
from .plan import Run, metrics_of, point_name, sweep_plan
from .plans import PLANS, Plan, plan_runs, with_options
from .sweep import sweep

__all__ = ["Run", "sweep_plan", "point_name", "metrics_of", "Plan", "PLANS", "with_options", "plan_runs", "run_state",
           "train_runs", "Case", "evaluate_cases", "evaluate_checkpoint", "evaluate_runs", "aggregate", "mean_history",
           "write_results", "sweep"]
