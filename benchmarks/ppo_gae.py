"""GAE of an HGAT critic with one critic call per state, against TorchRL's two (issue 24): a ratio and the
exactness, measured in one process.

    python benchmarks/ppo_gae.py [--repeats 5] [--set SECTION.FIELD=VALUE ...] [--out benchmarks/results/ppo_gae]

HGAT-MAPPO (``algo=mappo model=hgat``) at UAV recon N = 20, hidden 128, fp32, one torch thread, 32 worlds and a
3,200-frame batch (100 steps, the episode's length), seeded; ``--set`` changes any of it. One collector batch of
the seeded policy goes through :meth:`~torchrl_hgat.algorithms._ppo.PPO.process_batch` both ways, alternating:

- ``one call per state``: :func:`~torchrl_hgat.algorithms._ppo.state_and_next_values` (the default since
  session 13): the critic on every state, then on the next states that are no later state of the batch (its
  last step, and a step before a reset);
- ``two calls``: the loss's ``MultiAgentGAE``, which runs the critic on every transition and on every next state.

Timed in thread CPU seconds (waiting for a core does not count), median over ``--repeats``. Exactness: the max
absolute difference of the advantages and value targets. Writes ``ppo_gae.json`` with the command, the machine
(``lscpu`` model and flags, cores, load) and the versions.
"""
from __future__ import annotations

import argparse
import functools
import json
import statistics
import sys
import time
from pathlib import Path

import torch

from torchrl_hgat.bookkeeping import versions
from torchrl_hgat.config import parse_overrides
from torchrl_hgat.train import check_config, make_collector
from update_levers import machine  # benchmarks/ is on the path of a script run from there

RECIPE = ["env=uav_recon", "env.n_uavs=20", "algo=mappo", "model=hgat", "model.hidden=128", "model.dtype=fp32",
          "env.num_envs=32", "training.frames_per_batch=3200", "training.seed=0", "training.threads=1",
          "training.logger=none"]


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--repeats", type=int, default=5, help="timed calls per way (median kept)")
    parser.add_argument("--set", nargs="*", action="extend", default=[], metavar="SECTION.FIELD=VALUE", help="overrides of the recipe")
    parser.add_argument("--out", default="benchmarks/results/ppo_gae", help="output folder")
    args = parser.parse_args()
    torch.set_num_threads(1)
    cfg = parse_overrides(RECIPE + args.set)
    algorithm = check_config(cfg)
    torch.manual_seed(0)
    nets = algorithm.build_networks(cfg.env.make(num_envs=1, seed=0))
    groups = list(nets)
    for g in groups:
        algorithm.make_loss(g, nets[g])
    if set(algorithm.estimators) != set(groups):
        raise SystemExit(f"the critic of {cfg.algo.name} with critic_model={cfg.model.critic} is not an HGAT: "
                         "nothing to compare")
    collector, shutdown = make_collector(cfg, functools.partial(algorithm.make_env, nets),
                                         algorithm.collection_policy(nets, 0.0), cfg.training.frames_per_batch,
                                         seed=0)
    batch = next(iter(collector))
    shutdown()
    estimators = dict(algorithm.estimators)

    def run(one_call: bool):
        algorithm.estimators.clear()
        if one_call:
            algorithm.estimators.update(estimators)
        start = time.thread_time()
        out = algorithm.process_batch(batch.clone(), groups)
        return time.thread_time() - start, out

    outputs, times = {}, {True: [], False: []}
    for r in range(args.repeats + 1):
        for one_call in (True, False):
            seconds, outputs[one_call] = run(one_call)
            if r:  # the first call of each way warms up
                times[one_call].append(seconds)
    diff = {key: max(float((outputs[True][g, key] - outputs[False][g, key]).abs().max()) for g in groups)
            for key in ("advantage", "value_target")}
    fast, slow = statistics.median(times[True]), statistics.median(times[False])
    result = {"command": "python " + " ".join([Path(sys.argv[0]).as_posix(), *sys.argv[1:]]),
              "recipe": RECIPE + args.set, "batch": list(batch.shape), "machine": machine(), "versions": versions(),
              "threads": torch.get_num_threads(),
              "seconds": {"one call per state": fast, "two calls": slow}, "ratio": slow / fast,
              "max_abs_diff": diff, "resets_in_batch": int(batch["next", "done"][..., :-1, :].sum())}
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    (out / "ppo_gae.json").write_text(json.dumps(result, indent=2))
    print(f"batch {list(batch.shape)}: one call per state {fast:.2f} s, two calls {slow:.2f} s, x{slow / fast:.2f}; "
          f"max |d advantage| {diff['advantage']:.1e}, |d value target| {diff['value_target']:.1e}; "
          f"load {result['machine']['load_average']}")
    print(f"wrote {out / 'ppo_gae.json'}")


if __name__ == "__main__":
    main()
