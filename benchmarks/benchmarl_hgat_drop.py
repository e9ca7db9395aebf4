"""BenchMARL's ``Hgat`` three ways: sparse (its default), dense with the PoIs nobody observes dropped, and dense with
every entity kept (issue 21): ratios and the exactness, measured in one process.

    python benchmarks/benchmarl_hgat_drop.py [--frames 400] [--repeats 7] [--frame absolute|egocentric]
        [--out benchmarks/results/benchmarl_hgat_drop]

A BenchMARL MAPPO ``Experiment`` of ``benchmarl_baselines.py``'s UAV recon task (N = 20 UAVs, 120 PoIs) and HGAT model
(``HgatConfig``: hidden 128, 4 heads, one hop, no GRU; ``--frame``, default absolute), one torch thread; ``--frames``
states of a seeded random rollout (BenchMARL's MAPPO minibatch: 400). For the policy's and the critic's ``Hgat``, the
core (:class:`~torchrl_hgat.modules.networks.HGATCore`: encoders, observation and communication HGAT; the head is
the same every way) runs forward and backward on the minibatch each way, in turn (``Hgat.features``):

- ``sparse``: the unobserved entities dropped, attention over the masks' True entries (``attention="sparse"``,
  ``Hgat``'s default path outside ``torch.vmap``: collection and the losses' minibatches; since session 17),
- ``dropped``: the unobserved entities dropped, masked dense attention (``attention="dense"``; session 16),
- ``all kept``: every entity, dense (the path under ``torch.vmap``, i.e. torchrl's GAE; every path before session 16).

Timed in thread CPU seconds (waiting for a core does not count), median over ``--repeats``. Exactness: the max
absolute difference of the features and of the gradients from ``all kept`` (beside the largest gradient). Writes
``benchmarl_hgat_drop.json`` with the command, the machine (``lscpu`` model and flags, cores, load) and the versions.
"""
from __future__ import annotations

import argparse
import json
import statistics
import sys
import tempfile
import time
from pathlib import Path

import torch

import torchrl_hgat.benchmarl  # noqa: F401  (first: BenchMARL's aliases)
from torchrl_hgat.benchmarl.model import Hgat
from torchrl_hgat.bookkeeping import versions
from benchmarl_baselines import SECTIONS, experiment_config, make_model, make_task  # noqa: E402  (benchmarks/ is on the path)
from update_levers import machine  # noqa: E402

from benchmarl.algorithms import MappoConfig  # noqa: E402
from benchmarl.experiment import Experiment  # noqa: E402


WAYS = {"sparse": (True, False), "dropped": (False, False), "all kept": (False, True)}  # way: (sparse, keep_all)


def core_step(model: Hgat, td, way: str):
    """The core's features ``[frames, N, D]`` and its parameters' gradients after ``features.square().sum()``."""
    model.sparse, keep_all = WAYS[way]
    model.zero_grad()
    x = model.features(*model.core_inputs(td), keep_all=keep_all)
    x.square().sum().backward()
    return x.detach(), [p.grad.clone() for p in model.core.parameters() if p.grad is not None]


def main(argv=None) -> dict:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--frames", type=int, default=400, help="states in the minibatch")
    parser.add_argument("--repeats", type=int, default=7, help="timed repeats of each way")
    parser.add_argument("--frame", default="absolute", choices=("absolute", "egocentric"), help="HgatConfig.frame")
    parser.add_argument("--out", type=Path, default=Path("benchmarks/results/benchmarl_hgat_drop"))
    args = parser.parse_args(argv)
    for name in ("frames", "repeats"):
        if getattr(args, name) < 1:
            parser.error(f"--{name} must be >= 1, got {getattr(args, name)}")
    torch.set_num_threads(1)
    torch.manual_seed(0)
    sets = {**{s: {} for s in SECTIONS}, "hgat": {"frame": args.frame}}
    task = make_task("uav_recon", sets)
    model_config = make_model("hgat", task, sets)
    config = experiment_config(args.frames, 1, sets, Path(tempfile.mkdtemp()))
    exp = Experiment(task=task, algorithm_config=MappoConfig.get_from_yaml(), model_config=model_config,
                     critic_model_config=model_config, seed=0, config=config)
    with torch.no_grad():
        td = exp.test_env.rollout(-(-args.frames // exp.test_env.batch_size[0]), break_when_any_done=False)
    td = td.flatten(0, 1)[:args.frames]
    seen = td["uav", "obs_mask", "poi"].any(-2).sum(-1).float()
    models = {"policy": next(m for m in exp.policy.modules() if isinstance(m, Hgat)),
              "critic": next(m for m in exp.losses["uav"].critic_network.modules() if isinstance(m, Hgat))}
    rows = {}
    for name, model in models.items():
        seconds = {way: [] for way in WAYS}
        for _ in range(args.repeats):
            for way in WAYS:
                start = time.thread_time()
                core_step(model, td, way)
                seconds[way].append(time.thread_time() - start)
        (x0, g0) = core_step(model, td, "all kept")
        median = {way: statistics.median(s) for way, s in seconds.items()}
        rows[name] = {**{f"{way} s": median[way] for way in WAYS}, "max |grad|": max(float(a.abs().max()) for a in g0)}
        for way in ("sparse", "dropped"):
            x1, g1 = core_step(model, td, way)
            rows[name][f"{way} speed-up"] = median["all kept"] / median[way]
            rows[name][f"{way} max |d features|"] = float((x1 - x0).abs().max())
            rows[name][f"{way} max |d grad|"] = max(float((a - b).abs().max()) for a, b in zip(g1, g0))
        model.sparse = True
        row = rows[name]
        against = ", ".join(f"{way} x{row[f'{way} speed-up']:.2f} (max |d grad| {row[f'{way} max |d grad|']:.1e})"
                            for way in ("sparse", "dropped"))
        print(f"{name}: " + ", ".join(f"{way} {median[way]:.3f} s" for way in WAYS) + f"; against all kept: {against}, "
              f"of max |grad| {row['max |grad|']:.1e}", flush=True)
    result = {"command": "python " + " ".join(["benchmarks/benchmarl_hgat_drop.py", *sys.argv[1:]]),
              "machine": machine(), "versions": versions(), "task": task.config, "frame": args.frame,
              "frames": args.frames, "repeats": args.repeats,
              "observed PoIs per world": {"mean": float(seen.mean()), "max": float(seen.max())}, "rows": rows}
    args.out.mkdir(parents=True, exist_ok=True)
    (args.out / "benchmarl_hgat_drop.json").write_text(json.dumps(result, indent=1))
    print(f"wrote {args.out / 'benchmarl_hgat_drop.json'}")
    return result


if __name__ == "__main__":
    main()
