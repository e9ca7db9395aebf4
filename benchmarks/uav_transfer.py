"""Transfer of learned policies across team sizes on UAV recon (paper Figure 6), next to random and greedy.

    python -m benchmarks.uav_transfer --checkpoint policies/uav_recon_n20.pt \
        --sizes 10 20 30 40 --episodes 200 --out outputs/uav_transfer
    # several policies side by side ([LABEL=]PATH; the label defaults to the algorithm's name):
        --checkpoint HGAT-VB=vb.pt HGAT-AC=ac.pt
    # optionally, policies trained at other sizes to compare with the (first) transferred one:
        --trained-at 10=PATH 30=PATH

Evaluates every policy over ``--episodes`` episodes at each N: each checkpoint under the paper's protocol
(epsilon = 0.3) and with no random actions (epsilon = 0: greedy for HGAT-VB; for HGAT-AC, actions sampled
from pi), ``--trained-at`` checkpoints at their own N, the random policy and the greedy coverage heuristic
(as it is, and under the same epsilon = 0.3 as the learned policies). Seeded: a rerun gives the same figures.
Writes ``OUT.json`` (means, stds, command, the machine block) and ``OUT.png`` (coverage, fairness and energy
against N).
"""
from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import torch
from matplotlib.figure import Figure
from tensordict.nn import TensorDictSequential

from benchmarks.common import command, machine, write_json
from torchrl_hgat.algorithms import get_algorithm
from torchrl_hgat.checkpoint import checkpoint_config, load_checkpoint, load_networks
from torchrl_hgat.config import parse_overrides
from torchrl_hgat.evaluation import evaluate
from torchrl_hgat.heuristics import GreedyCoveragePolicy, RandomPolicy
from torchrl_hgat.modules import random_actions
from torchrl_hgat.plots import save_figure

LABELS = {"hgat_vb": "HGAT-VB", "hgat_ac": "HGAT-AC"}

METRICS = ("coverage", "fairness", "energy")


def eval_checkpoint(path, n_uavs: int, epsilon: float, episodes: int, seed: int) -> dict:
    state = load_checkpoint(path)
    cfg = parse_overrides([f"env.n_uavs={n_uavs}"], base=checkpoint_config(state))
    algo = get_algorithm(cfg)
    nets = load_networks(state, cfg.env.make(num_envs=1))
    for net in nets.values():
        net.eval()
    return evaluate(lambda n, s: algo.make_env(nets, num_envs=n, seed=seed + s),
                    lambda env: algo.policy(nets, epsilon), episodes, seed=seed)


def eval_baseline(name: str, base_cfg, n_uavs: int, episodes: int, seed: int, epsilon: float = 0.0) -> dict:
    """The random policy or the greedy coverage heuristic; with ``epsilon``, each UAV's action is replaced by
    a uniform one with that probability, the test protocol of the learned policy."""
    cfg = parse_overrides([f"env.n_uavs={n_uavs}"], base=base_cfg)

    def policy(env):
        if name == "random":
            return RandomPolicy("uav", generator=torch.Generator().manual_seed(seed))
        greedy = GreedyCoveragePolicy(recon_range=cfg.env.recon_range, area_size=cfg.env.area_size,
                                      max_speed=cfg.env.max_speed, acc=cfg.env.acc)
        if not epsilon:
            return greedy
        return TensorDictSequential(greedy, random_actions("uav", 5, epsilon))

    return evaluate(lambda n, s: cfg.env.make(num_envs=n, seed=seed + s), policy, episodes, seed=seed)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--checkpoint", required=True, nargs="+", help="[LABEL=]PATH of each policy")
    parser.add_argument("--sizes", type=int, nargs="+", default=[10, 20, 30, 40])
    parser.add_argument("--episodes", type=int, default=200)
    parser.add_argument("--seed", type=int, default=1000)
    parser.add_argument("--trained-at", nargs="*", default=[], help="N=PATH of policies trained at N")
    parser.add_argument("--out", default="outputs/uav_transfer", help="stem of OUT.json and OUT.png")
    args = parser.parse_args()
    checkpoints = {}
    for item in args.checkpoint:
        label, sep, path = item.rpartition("=")
        checkpoints[label if sep else LABELS.get(checkpoint_config(load_checkpoint(path)).algo.name, path)] = path
    first_label, first_path = next(iter(checkpoints.items()))
    base_cfg = checkpoint_config(load_checkpoint(first_path))
    trained_at = {int(k): v for k, v in (item.split("=", 1) for item in args.trained_at)}

    results: dict[str, dict[int, dict]] = {f"{label} (eps={eps})": {} for label in checkpoints for eps in (0.3, 0)}
    results |= {"random": {}, "greedy heuristic": {}, "greedy heuristic (eps=0.3)": {}}
    if trained_at:
        results[f"{first_label} trained at N (eps=0.3)"] = {}
    start = time.time()
    for n in args.sizes:
        for label, path in checkpoints.items():
            results[f"{label} (eps=0.3)"][n] = eval_checkpoint(path, n, 0.3, args.episodes, args.seed)
            results[f"{label} (eps=0)"][n] = eval_checkpoint(path, n, 0.0, args.episodes, args.seed)
        results["random"][n] = eval_baseline("random", base_cfg, n, args.episodes, args.seed)
        results["greedy heuristic"][n] = eval_baseline("greedy", base_cfg, n, args.episodes, args.seed)
        results["greedy heuristic (eps=0.3)"][n] = eval_baseline("greedy", base_cfg, n, args.episodes, args.seed, 0.3)
        if n in trained_at:
            results[f"{first_label} trained at N (eps=0.3)"][n] = eval_checkpoint(trained_at[n], n, 0.3,
                                                                                  args.episodes, args.seed)
        print(f"N={n}: " + "  ".join(f"{name}: C {r[n]['coverage']['mean']:.3f} F {r[n]['fairness']['mean']:.3f} "
                                      f"E {r[n]['energy']['mean']:.3f}" for name, r in results.items() if n in r))

    out = Path(args.out)
    payload = {"command": command("uav_transfer", sys.argv[1:]), "episodes": args.episodes,
               "checkpoints": checkpoints, "trained_at": trained_at, "seconds": time.time() - start,
               "machine": machine(), "results": {k: {str(n): v for n, v in r.items()} for k, r in results.items()}}
    write_json(out.with_suffix(".json"), payload)

    fig = Figure(figsize=(13, 3.6))
    axes = fig.subplots(1, 3)
    for ax, metric in zip(axes, METRICS):
        for name, r in results.items():
            ns = sorted(r)
            if ns:
                ax.errorbar(ns, [r[n][metric]["mean"] for n in ns], yerr=[r[n][metric]["std"] for n in ns],
                            marker="o", capsize=3, label=name)
        ax.set_title(metric)
        ax.set_xlabel("number of UAVs N")
        ax.set_xticks(args.sizes)
        ax.grid(alpha=0.3)
    axes[0].legend(fontsize=7)
    fig.suptitle(f"UAV recon transfer of policies trained at N={base_cfg.env.n_uavs} ({args.episodes} episodes each)")
    fig.tight_layout()
    save_figure(fig, out.with_suffix(".png"))
    print(f"wrote {out.with_suffix('.json')} and {out.with_suffix('.png')}")


if __name__ == "__main__":
    main()
