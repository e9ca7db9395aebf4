"""VMAS discovery at growing N: where an acting step's time goes (issue 22).

For each N (agents; 1.4 N targets; the world's half side sqrt(N/5), VMAS's density at its defaults of 5 agents and
7 targets in [-1, 1]²), one world, one thread: the raw VMAS step (``vmas.make_env``, random discrete actions), and
in ``VmasEntityEnv`` with an untrained HGAT-VB Q-network (``env=vmas algo=hgat_vb``, hidden 128, fp32) the policy's
forward and the wrapped env step apart, medians over ``--steps`` steps after one warm-up. Also the number of
VMAS's pairwise ``collides`` calls in one raw step (``cProfile``), which grows with the square of the entities.

``python benchmarks/vmas_scaling.py [--sizes 5 20 100] [--steps 3] [--out benchmarks/results/vmas_scaling/vmas_scaling]``
writes OUT.json and prints a table.
"""
from __future__ import annotations

import argparse
import cProfile
import json
import math
import os
import pstats
import statistics
import sys
import time
from pathlib import Path

import torch

from torchrl_hgat.bookkeeping import cpu_model, versions


def overrides(n: int) -> list[str]:
    """``env=vmas`` discovery at ``n`` agents and VMAS's default density."""
    semi = math.sqrt(n / 5)
    return ["env=vmas", "env.scenario=discovery", f"env.n_agents={n}", f"env.n_targets={round(7 * n / 5)}",
            "env.num_envs=1", f"env.kwargs=x_semidim={semi:.4f},y_semidim={semi:.4f}"]


def raw_vmas(n: int, steps: int) -> dict:
    """Median raw VMAS step (ms) and the ``collides`` calls of one step."""
    import vmas

    semi = math.sqrt(n / 5)
    env = vmas.make_env("discovery", num_envs=1, device="cpu", continuous_actions=False, seed=0, n_agents=n,
                        n_targets=round(7 * n / 5), x_semidim=semi, y_semidim=semi, targets_respawn=False)
    env.reset()
    gen, times = torch.Generator().manual_seed(0), []
    for i in range(steps + 1):
        actions = [torch.randint(0, 5, (1,), generator=gen) for _ in range(n)]
        start = time.perf_counter()
        env.step(actions)
        if i:
            times.append(time.perf_counter() - start)
    profile = cProfile.Profile()
    profile.enable()
    env.step([torch.randint(0, 5, (1,), generator=gen) for _ in range(n)])
    profile.disable()
    calls = sum(stat[1] for func, stat in pstats.Stats(profile).stats.items() if func[2] == "collides")
    return {"raw_step_ms": 1e3 * statistics.median(times), "collides_calls_per_step": calls}


def wrapped(n: int, steps: int) -> dict:
    """Median policy forward and wrapped env step (ms) of HGAT-VB in ``VmasEntityEnv``, and what it emits."""
    from torchrl_hgat.config import parse_overrides
    from torchrl_hgat.train import check_config

    torch.manual_seed(0)
    cfg = parse_overrides([*overrides(n), "algo=hgat_vb", "model.hidden=128", "model.dtype=fp32",
                           "model.frame=absolute"])
    algorithm = check_config(cfg)
    nets = algorithm.build_networks(cfg.env.make(num_envs=1))
    env = algorithm.make_env(nets, num_envs=1, seed=0)
    policy = algorithm.policy(nets, 0.0)
    td, forward, step = env.reset(), [], []
    with torch.no_grad():
        for i in range(steps + 1):
            start = time.perf_counter()
            td = policy(td)
            middle = time.perf_counter()
            td = env.step_mdp(env.step(td))
            if i:
                forward.append(middle - start)
                step.append(time.perf_counter() - middle)
    masks = any("mask" in str(k) for k in td.keys(True, True))
    return {"policy_forward_ms": 1e3 * statistics.median(forward), "env_step_ms": 1e3 * statistics.median(step),
            "masks": "dense" if masks else "none (neighbour lists rebuilt from the states)"}


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--sizes", type=int, nargs="+", default=[5, 20, 100])
    p.add_argument("--steps", type=int, default=3, help="timed steps per size (after one warm-up)")
    p.add_argument("--out", default="benchmarks/results/vmas_scaling/vmas_scaling")
    args = p.parse_args(argv)
    torch.set_num_threads(1)
    load = os.getloadavg()[0]
    rows = []
    print("| N agents | targets | raw VMAS step ms | collides calls | HGAT forward ms | wrapped env step ms | masks |")
    print("|---|---|---|---|---|---|---|")
    for n in args.sizes:
        row = {"n_agents": n, "n_targets": round(7 * n / 5), **raw_vmas(n, args.steps), **wrapped(n, args.steps)}
        row["forward_us_per_agent"] = 1e3 * row["policy_forward_ms"] / n
        rows.append(row)
        print(f"| {n} | {row['n_targets']} | {row['raw_step_ms']:.0f} | {row['collides_calls_per_step']} | "
              f"{row['policy_forward_ms']:.1f} | {row['env_step_ms']:.0f} | {row['masks']} |", flush=True)
    result = {"command": "python benchmarks/vmas_scaling.py " + " ".join(sys.argv[1:] if argv is None else argv),
              "machine": {"cpu": cpu_model(), "cores": os.cpu_count(), "load_at_start_and_end": [load, os.getloadavg()[0]]},
              "versions": versions(), "threads": 1, "rows": rows}
    out = Path(args.out).with_suffix(".json")
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(json.dumps(result, indent=2))
    print(f"wrote {out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
