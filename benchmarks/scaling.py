"""Scaling of HGAT-VB to thousands of UAVs: dense masks against the sparse path.

For N in --sizes at the paper's density (area 200·sqrt(N/20), 6 PoIs per UAV, as Table 1 at N = 20), each cell
(N, path) runs in its own process and measures:

- decision: per-agent time of one acting step, HGAT-VB's Q-network forward (no grad, greedy) + the env step, on
  ``max(1, 1000 // N)`` worlds (1000 agents per batch where the world allows), median over steps after warm-up;
- update: per-agent-sample time of one DQN update (online + target forward, backward, Adam step) on a minibatch
  of ``max(1, 2560 // N)`` transitions (2560 agent-samples, the paper's 128 × 20, where the world allows);
- peak resident memory of the process (ru_maxrss) and the replay bytes per stored transition.

``dense``: the env emits the [N, N] and [N, n] masks (env.masks=dense) and the network runs masked attention;
``sparse``: the env emits none and the network rebuilds neighbour lists from the states with a cell list and runs
segment-softmax attention (env.masks=none). Dense is skipped where its masks alone would pass --dense-max-gb.

Then the quality of transfer at scale: coverage (eps = 0.3 and 0) of an N = 20 HGAT-VB checkpoint at larger N,
next to random and the greedy heuristic (on neighbour lists above the dense-mask size, as the networks); fewer episodes at
larger N (64 at N = 20, one at N = 10,000, where an episode is a million agent-decisions).

``python -m benchmarks.scaling [--sizes 20 100 300 1000 3000 10000] [--threads 1] [--checkpoint PT]
[--out benchmarks/results/scaling/scaling]`` writes OUT.json and OUT.png (``--checkpoint``: the shipped N = 20
policy by default).
"""
from __future__ import annotations

import argparse
import json
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from benchmarks.common import ROOT, at_end, command, machine, uav_world, write_json

SIZES = (20, 100, 300, 1000, 3000, 10000)
HIDDEN = 128  # the headline recipe's width


def cell(n_uavs: int, path: str, threads: int, steps: int) -> dict:
    """Measure one (N, path) cell in this process (see the module docstring)."""
    import resource

    import torch

    from torchrl_hgat.algorithms import get_algorithm
    from torchrl_hgat.bookkeeping import seed_everything
    from torchrl_hgat.config import parse_overrides

    torch.set_num_threads(threads)
    seed_everything(0)
    worlds = max(1, 1000 // n_uavs)
    masks = "dense" if path == "dense" else "none"
    cfg = parse_overrides([*uav_world(n_uavs), f"env.masks={masks}", f"env.num_envs={worlds}", f"model.hidden={HIDDEN}",
                           "model.dtype=fp32", "model.frame=absolute", "algo.n_steps=1"])
    algorithm = get_algorithm(cfg)
    nets = algorithm.build_networks(cfg.env.make(num_envs=1))
    env = algorithm.make_env(nets, seed=0)
    policy = algorithm.policy(nets, 0.0)
    td = env.reset()
    times = []
    with torch.no_grad():
        for step in range(steps + 2):
            start = time.perf_counter()
            td = env.step(policy(td))
            td = env.step_mdp(td)
            if step >= 2:
                times.append(time.perf_counter() - start)
        data = env.rollout(4, policy, break_when_any_done=False).reshape(-1)  # transitions to train on
    decision = statistics.median(times) / (worlds * n_uavs)

    batch = max(1, 2560 // n_uavs)
    loss = algorithm.make_loss("uav", nets["uav"])
    optimizer = algorithm.make_optimizer(algorithm.train_parameters(loss))
    gen = torch.Generator().manual_seed(0)
    update_times = []
    for i in range(7):
        sample = data[torch.randint(0, data.shape[0], (batch,), generator=gen)]
        start = time.perf_counter()
        out = loss(sample)
        total = sum(v for k, v in out.items() if k.startswith("loss_"))
        optimizer.zero_grad()
        total.backward()
        optimizer.step()
        if i >= 2:
            update_times.append(time.perf_counter() - start)
    update = statistics.median(update_times) / (batch * n_uavs)
    return {"n_uavs": n_uavs, "path": path, "worlds": worlds, "minibatch": batch, "threads": threads,
            "decision_us_per_agent": decision * 1e6, "update_us_per_agent_sample": update * 1e6,
            "replay_bytes_per_transition": stored_bytes(data[0], algorithm.scratch_keys),
            "peak_rss_mb": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024}


def stored_bytes(transition, scratch_keys) -> int:
    """Bytes of one transition as the replay buffer stores it (what the train loop drops is left out)."""
    kept = transition.exclude(*[("uav", k) for k in scratch_keys], ("uav", "episode_reward"),
                              ("next", "uav", "episode_reward"), "metrics", ("next", "metrics"), "collector")
    return sum(t.numel() * t.element_size() for t in kept.values(True, True))


def dense_mask_gb(n_uavs: int) -> float:
    """Bytes of one world's dense masks and distance matrices (bool [N,N]x2, [N,n]; float [N,N], [N,n]), in GB."""
    n = 6 * n_uavs
    return (n_uavs * (2 * n_uavs + n) + 4 * n_uavs * (n_uavs + n)) / 1e9


def quality(checkpoint: str, sizes, episodes_at_20: int, threads: int) -> list[dict]:
    """Coverage of ``checkpoint`` (trained at N = 20), random and greedy at each size (CLI evaluate, seeded)."""
    rows = []
    tmp = tempfile.mkdtemp(prefix="scaling_quality_")
    for n_uavs in sizes:
        episodes = max(1, min(episodes_at_20, episodes_at_20 * 40 // n_uavs))  # 64, 25, 8, 2, 1 at 20 .. 10000
        runs = [("hgat_vb (trained at 20)", ["--checkpoint", checkpoint], "0.3"),
                ("hgat_vb (trained at 20)", ["--checkpoint", checkpoint], "0"), ("random", ["--baseline", "random"], "0")]
        runs.append(("greedy", ["--baseline", "greedy"], "0"))
        for name, policy, eps in runs:
            out = Path(tmp) / f"quality_{n_uavs}_{name.split()[0]}_{eps}.json"
            cmd = [sys.executable, "-m", "torchrl_hgat", "evaluate", *policy, "--episodes", str(episodes),
                   "--epsilon", eps, "--chunk", str(max(1, 1000 // n_uavs)), "--out", str(out), *uav_world(n_uavs), "env.masks=auto"]
            start = time.perf_counter()
            subprocess.run(cmd, check=True, capture_output=True, text=True,
                           env={"OMP_NUM_THREADS": str(threads), "PATH": "/usr/bin:/bin"})
            metrics = json.loads(out.read_text())["metrics"]
            rows.append({"n_uavs": n_uavs, "policy": name, "epsilon": float(eps), "episodes": episodes,
                         "seconds": time.perf_counter() - start,
                         **{f"{m}_mean": v["mean"] for m, v in metrics.items()},
                         **{f"{m}_std": v["std"] for m, v in metrics.items()}})
            print(f"N={n_uavs:>5} {name:<24} eps={eps:<3} coverage {metrics['coverage']['mean']:.3f} "
                  f"± {metrics['coverage']['std']:.3f} ({episodes} episodes)", flush=True)
    return rows


def plot(result: dict, path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.ticker import NullFormatter, ScalarFormatter

    panels = (("decision_us_per_agent", "decision (env step + forward), µs per agent"),
              ("update_us_per_agent_sample", "DQN update, µs per agent-sample"),
              ("peak_rss_mb", "peak memory, MB"), ("replay_bytes_per_transition", "replay bytes per transition"))
    fig, axes = plt.subplots(1, 5, figsize=(24, 4.4))
    sizes = sorted({c["n_uavs"] for c in result["cells"]})
    for (key, label), ax in zip(panels, axes):
        for path_name, style in (("dense", "o--"), ("sparse", "s-")):
            rows = [r for r in result["cells"] if r["path"] == path_name and key in r]
            ax.plot([r["n_uavs"] for r in rows], [r[key] for r in rows], style, label=path_name)
        ax.set_title(label, fontsize=10)
    quality = result["quality"]
    for name, eps, style in (("hgat_vb (trained at 20)", 0.3, "s-"), ("hgat_vb (trained at 20)", 0.0, "s:"),
                             ("greedy", 0.0, "^--"), ("random", 0.0, "x--")):
        rows = [q for q in quality if q["policy"] == name and q["epsilon"] == eps]
        if rows:
            axes[4].errorbar([q["n_uavs"] for q in rows], [q["coverage_mean"] for q in rows],
                             [q["coverage_std"] for q in rows], fmt=style, capsize=3, label=f"{name}, eps={eps:g}")
    axes[4].set_title("coverage at N (constant density)", fontsize=10)
    for i, ax in enumerate(axes):
        ax.set_xscale("log")
        if i < 4:
            ax.set_yscale("log")
        ax.set_xticks(sizes)
        ax.xaxis.set_major_formatter(ScalarFormatter())
        ax.xaxis.set_minor_formatter(NullFormatter())
        ax.set_xlabel("N (UAVs; 6N PoIs)")
        ax.legend(fontsize=8)
        ax.grid(alpha=0.3)
    threads = next(c["threads"] for c in result["cells"] if "threads" in c)
    fig.suptitle(f"HGAT-VB hidden {result['hidden']}, fp32, {threads} thread(s): dense masks vs the sparse path")
    fig.tight_layout()
    fig.savefig(path, dpi=100)


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--sizes", type=int, nargs="+", default=list(SIZES))
    p.add_argument("--threads", type=int, default=1)
    p.add_argument("--steps", type=int, default=10, help="timed acting steps per cell")
    p.add_argument("--dense-max-gb", type=float, default=1.0)
    p.add_argument("--checkpoint", default="policies/uav_recon_n20.pt")
    p.add_argument("--quality-sizes", type=int, nargs="*", default=[20, 100, 300, 1000, 10000])
    p.add_argument("--quality-episodes", type=int, default=64, help="episodes at N = 20 (fewer at larger N)")
    p.add_argument("--out", default="benchmarks/results/scaling/scaling")
    p.add_argument("--cell", nargs=2, metavar=("N", "PATH"), help=argparse.SUPPRESS)
    args = p.parse_args()
    if args.cell:
        print(json.dumps(cell(int(args.cell[0]), args.cell[1], args.threads, args.steps)))
        return

    import torch

    torch.set_num_threads(args.threads)
    block = machine()
    cells = []
    for n_uavs in args.sizes:
        for path in ("dense", "sparse"):
            if path == "dense" and dense_mask_gb(n_uavs) > args.dense_max_gb:
                cells.append({"n_uavs": n_uavs, "path": path,
                              "skipped": f"dense masks need {dense_mask_gb(n_uavs):.1f} GB per world"})
                print(f"N={n_uavs:>5} {path:<6} skipped: {cells[-1]['skipped']}", flush=True)
                continue
            out = subprocess.run([sys.executable, "-m", "benchmarks.scaling", "--cell", str(n_uavs), path,
                                  "--threads", str(args.threads), "--steps", str(args.steps)],
                                 check=True, capture_output=True, text=True, cwd=ROOT)
            cells.append(json.loads(out.stdout.strip().splitlines()[-1]))
            r = cells[-1]
            print(f"N={n_uavs:>5} {path:<6} decision {r['decision_us_per_agent']:8.1f} µs/agent  update "
                  f"{r['update_us_per_agent_sample']:8.1f} µs/agent-sample  peak {r['peak_rss_mb']:7.0f} MB  replay "
                  f"{r['replay_bytes_per_transition'] / 1e3:9.1f} kB/transition", flush=True)
    # the baseline: what env.masks=auto / model.attention=auto run at the smallest N (dense up to 2^18 pairs)
    smallest = min(args.sizes)
    auto = "dense" if smallest * 7 * smallest <= 2 ** 18 else "sparse"
    base = next(c for c in cells if c["n_uavs"] == smallest and c["path"] == auto)
    for c in cells:
        if "skipped" not in c:
            for key in ("decision_us_per_agent", "update_us_per_agent_sample"):
                c[key.replace("_us_", "_ratio_to_auto_at_smallest_")] = c[key] / base[key]
    sparse = {c["n_uavs"]: c for c in cells if c["path"] == "sparse" and "skipped" not in c}
    targets = {f"sparse decision at N={n} / {auto} at N={smallest} <= {limit}":
               {"ratio": sparse[n]["decision_ratio_to_auto_at_smallest_per_agent"],
                "met": sparse[n]["decision_ratio_to_auto_at_smallest_per_agent"] <= limit}
               for n, limit in ((3000, 2.0), (10000, 3.0)) if n in sparse}
    for name, t in targets.items():
        print(f"target {name}: {t['ratio']:.2f} ({'met' if t['met'] else 'missed'})")
    quality_rows = (quality(args.checkpoint, args.quality_sizes, args.quality_episodes, args.threads)
                    if args.quality_sizes else [])
    result = {"command": command("scaling", sys.argv[1:]), "machine": at_end(block), "hidden": HIDDEN, "baseline": f"{auto} at N={smallest}", "targets": targets,
              "cells": cells, "quality": quality_rows}
    out = Path(args.out)
    write_json(out.with_suffix(".json"), result)
    plot(result, out.with_suffix(".png"))
    print(f"wrote {out.with_suffix('.json')} and {out.with_suffix('.png')}")


if __name__ == "__main__":
    main()
