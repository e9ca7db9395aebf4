"""Collection throughput: frames/s of the single-process collector against Ray workers on this machine.

Each setting collects with the training loop's own collector (``torchrl_hgat.train.make_collector``): the
HGAT-VB collection policy (epsilon-greedy) acting in UAV recon, ``--num-envs`` worlds in all (split evenly
across the Ray workers), ``--frames-per-batch`` frames per batch. Ray runs sync the policy weights to every
worker before each batch, as in training; no gradient updates run (the networks stay at their initial weights),
so the figures are what collection alone costs. The first ``--warmup`` batches are not timed; Ray's start-up
(``ray.init`` and the workers' construction) is reported apart. Settings: ``local`` (one ``Collector`` in this
process, ``--threads`` torch threads) and ``ray`` with each of ``--workers`` local workers (``--threads``
threads each). Writes ``results/ray_collection/ray_collection.json`` (``--out``) with the command and the
machine block.

Run: ``python -m benchmarks.ray_collection`` (needs ``pip install -e ".[ray]"``).
"""
from __future__ import annotations

import argparse
import dataclasses
import functools
import sys
import time
from pathlib import Path

import torch

from benchmarks.common import RESULTS, at_end, command, machine, write_json
from torchrl_hgat.algorithms import get_algorithm
from torchrl_hgat.bookkeeping import quiet_torchrl, seed_everything
from torchrl_hgat.config import parse_overrides
from torchrl_hgat.train import make_collector


def measure(cfg, env_fn, policy, batches: int, warmup: int) -> dict:
    """Frames/s of ``batches`` timed batches of the collector ``cfg.collector`` describes."""
    fpb = cfg.training.frames_per_batch
    begin = time.perf_counter()
    collector, shutdown = make_collector(cfg, env_fn, policy, (warmup + batches) * fpb, seed=0)
    startup = time.perf_counter() - begin
    try:
        batches_left = iter(collector)
        for _ in range(warmup):
            next(batches_left)
        start = time.perf_counter()
        frames = sum(data.numel() for data in batches_left)
        seconds = time.perf_counter() - start
    finally:
        shutdown()
    return {"frames": frames, "seconds": seconds, "frames_per_second": frames / seconds, "startup_seconds": startup}


def main(argv=None) -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--num-envs", type=int, default=64, help="worlds in all (a multiple of every --workers)")
    p.add_argument("--frames-per-batch", type=int, default=3200, help="frames per batch (a multiple of --num-envs)")
    p.add_argument("--batches", type=int, default=10, help="timed batches per setting")
    p.add_argument("--warmup", type=int, default=1, help="untimed batches first")
    p.add_argument("--workers", type=int, nargs="+", default=[1, 2], help="Ray worker counts to measure")
    p.add_argument("--threads", type=int, default=1, help="torch threads of the local collector and of each worker")
    p.add_argument("--out", type=Path, default=RESULTS / "ray_collection" / "ray_collection.json")
    p.add_argument("overrides", nargs="*", help="config overrides, e.g. env.n_uavs=10 model.hidden=64")
    args = p.parse_args(argv)

    base = ["model.dtype=fp32", "model.frame=absolute", f"env.num_envs={args.num_envs}",
            f"training.frames_per_batch={args.frames_per_batch}",
            f"collector.worker_threads={args.threads}", *args.overrides]
    torch.set_num_threads(args.threads)
    block = machine(("ray",))
    seed_everything(0)
    cfg = parse_overrides(base)
    algorithm = get_algorithm(cfg)
    nets = algorithm.build_networks(cfg.env.make(num_envs=1, seed=0))
    policy = algorithm.collection_policy(nets, 0.3)
    env_fn = functools.partial(algorithm.make_env, nets)

    settings = [("local", 1)] + [("ray", k) for k in args.workers]
    results = []
    with quiet_torchrl():
        for backend, workers in settings:
            cfg = parse_overrides(base + [f"collector.backend={backend}", f"collector.num_workers={workers}"])
            row = {"backend": backend, "workers": workers if backend == "ray" else 0,
                   **measure(cfg, env_fn, policy, args.batches, args.warmup)}
            row["ratio_to_local"] = row["frames_per_second"] / results[0]["frames_per_second"] if results else 1.0
            results.append(row)
            print(f"{backend:5s} workers={row['workers']}  {row['frames_per_second']:10.1f} frames/s  "
                  f"x{row['ratio_to_local']:.2f} of local  (start-up {row['startup_seconds']:.1f} s)", flush=True)

    out = {"command": command("ray_collection", argv if argv is not None else sys.argv[1:]),
           "what": "collection only: policy acting + env steps (+ the weight sync before each Ray batch), "
                   "no gradient updates; start-up not timed",
           "config": {"env": dataclasses.asdict(cfg.env), "model": dataclasses.asdict(cfg.model), "frames_per_batch": args.frames_per_batch,
                      "batches": args.batches, "warmup": args.warmup, "threads": args.threads},
           "machine": at_end(block), "results": results}
    print(f"wrote {write_json(args.out, out)}")


if __name__ == "__main__":
    main()
