"""BenchMARL's ``Hgat`` with the PoIs nobody observes dropped, against every entity kept (issue 21): a ratio and the
exactness, measured in one process.

    python benchmarks/benchmarl_hgat_drop.py [--frames 400] [--repeats 7] [--out benchmarks/results/benchmarl_hgat_drop]

A BenchMARL MAPPO ``Experiment`` of ``benchmarl_baselines.py``'s UAV recon task (N = 20 UAVs, 120 PoIs) and HGAT model
(``HgatConfig``: hidden 128, 4 heads, one hop, no GRU), one torch thread; ``--frames`` states of a seeded
random rollout (BenchMARL's MAPPO minibatch: 400). For the policy's and the critic's ``Hgat``, the core
(:class:`~torchrl_hgat.modules.networks.HGATCore`: encoders, observation and communication HGAT; the head is the
same both ways) runs forward and backward on the minibatch both ways, alternating:

- ``dropped``: the entities no agent of their world observes are left out (``Hgat``'s path outside ``torch.vmap``:
  collection and the losses' minibatches),
- ``all kept``: every entity (its path under ``torch.vmap``, i.e. torchrl's GAE, and every path before session 16).

Timed in thread CPU seconds (waiting for a core does not count), median over ``--repeats``. Exactness: the max
absolute difference of the features and of the gradients (beside the largest gradient). Writes ``benchmarl_hgat_drop.json`` with the command,
the machine (``lscpu`` model and flags, cores, load) and the versions.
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


def core_step(model: Hgat, td, keep_all: bool):
    """The core's features ``[frames, N, D]`` and its parameters' gradients after ``features.square().sum()``."""
    a = model.agent_group
    states = {g: td.get(("entities", g)) for g in model.core.entity_groups}
    masks = {g: td.get((a, "obs_mask", g)) for g in model.core.obs_groups}
    comm = td.get((a, "comm_mask", a)) if model.core.comm is not None else None
    model.zero_grad()
    x = model.core(states, masks, comm, return_attention=keep_all)[0]
    x.square().sum().backward()
    return x.detach(), [p.grad.clone() for p in model.core.parameters() if p.grad is not None]


def main(argv=None) -> dict:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--frames", type=int, default=400, help="states in the minibatch")
    parser.add_argument("--repeats", type=int, default=7, help="timed repeats of each way")
    parser.add_argument("--out", type=Path, default=Path("benchmarks/results/benchmarl_hgat_drop"))
    args = parser.parse_args(argv)
    for name in ("frames", "repeats"):
        if getattr(args, name) < 1:
            parser.error(f"--{name} must be >= 1, got {getattr(args, name)}")
    torch.set_num_threads(1)
    torch.manual_seed(0)
    sets = {s: {} for s in SECTIONS}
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
        seconds = {"dropped": [], "all kept": []}
        for _ in range(args.repeats):
            for way, keep_all in (("dropped", False), ("all kept", True)):
                start = time.thread_time()
                core_step(model, td, keep_all)
                seconds[way].append(time.thread_time() - start)
        (x0, g0), (x1, g1) = core_step(model, td, False), core_step(model, td, True)
        rows[name] = {**{f"{way} s": statistics.median(s) for way, s in seconds.items()},
                      "speed-up": statistics.median(seconds["all kept"]) / statistics.median(seconds["dropped"]),
                      "max |d features|": float((x0 - x1).abs().max()),
                      "max |d grad|": max(float((a - b).abs().max()) for a, b in zip(g0, g1)),
                      "max |grad|": max(float(a.abs().max()) for a in g0)}
        print(f"{name}: dropped {rows[name]['dropped s']:.3f} s, all kept {rows[name]['all kept s']:.3f} s, "
              f"x{rows[name]['speed-up']:.2f}; max |d features| {rows[name]['max |d features|']:.1e}, "
              f"max |d grad| {rows[name]['max |d grad|']:.1e} (of max |grad| {rows[name]['max |grad|']:.1e})", flush=True)
    result = {"command": "python " + " ".join(["benchmarks/benchmarl_hgat_drop.py", *sys.argv[1:]]),
              "machine": machine(), "versions": versions(), "task": task.config,
              "frames": args.frames, "repeats": args.repeats,
              "observed PoIs per world": {"mean": float(seen.mean()), "max": float(seen.max())}, "rows": rows}
    args.out.mkdir(parents=True, exist_ok=True)
    (args.out / "benchmarl_hgat_drop.json").write_text(json.dumps(result, indent=1))
    print(f"wrote {args.out / 'benchmarl_hgat_drop.json'}")
    return result


if __name__ == "__main__":
    main()
