"""The main job: a short HGAT-VB training on UAV recon, then an evaluation next to random and greedy policies.

    python examples/quickstart.py [--minutes M] [--out outputs/quickstart]

Trains for ``--minutes`` of wall-clock on the paper's world (20 UAVs, 120 PoIs, T = 100) with a small
network, evaluates the result over 64 episodes under the paper's protocol (epsilon = 0.3) and greedily
(epsilon = 0), and writes to ``--out``: ``results.json``, ``training.png``, ``evaluation.png`` and
``episode.gif`` (one greedy episode of the trained policy). A few minutes of CPU training beat the random
policy's coverage; the paper's figures need far longer runs (see benchmarks/README.md).
"""
from __future__ import annotations

import argparse
import json
from pathlib import Path

import torch

from torchrl_hgat.config import parse_overrides
from torchrl_hgat.envs.render import rollout_gif
from torchrl_hgat.evaluation import evaluate
from torchrl_hgat.heuristics import GreedyCoveragePolicy, RandomPolicy
from torchrl_hgat.plots import plot_metric_bars, plot_training, read_history
from torchrl_hgat.train import make_env, make_policy, train, versions


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--minutes", type=float, default=3.0, help="training time")
    parser.add_argument("--out", default="outputs/quickstart", help="output folder")
    parser.add_argument("--episodes", type=int, default=64, help="evaluation episodes per policy")
    args = parser.parse_args()
    out = Path(args.out)

    # Training stops after --minutes (about 1,000 frames/s here with bf16); epsilon reaches 0.3 at 100K frames.
    frames = max(6400, int(args.minutes * 60 * 2000) // 3200 * 3200)
    cfg = parse_overrides([
        "env.num_envs=32", "model.hidden=64", "training.frames_per_batch=3200", "training.updates_per_batch=32",
        f"training.total_frames={frames}", f"training.time_limit_minutes={args.minutes}",
        "training.warmup_frames=3200", "algo.eps_decay_frames=100000",
        f"training.out_dir={out / 'run'}", "training.checkpoint_every=0", "training.eval_episodes=0",
    ])
    print(f"training HGAT-VB on UAV recon for {args.minutes} min ...")
    summary = train(cfg)
    plot_training({"HGAT-VB": read_history(summary["history"])}, out / "training.png")

    from torchrl_hgat.checkpoint import load_checkpoint, load_networks

    nets = load_networks(load_checkpoint(summary["checkpoint"]), cfg.env.make(num_envs=1))
    env_for = lambda n, seed: make_env(cfg, nets, num_envs=n, seed=1000 + seed)  # noqa: E731
    plain_env = lambda n, seed: cfg.env.make(num_envs=n, seed=1000 + seed)  # noqa: E731
    results = {
        "HGAT-VB (eps=0.3)": evaluate(env_for, lambda env: make_policy(nets, 0.3), args.episodes),
        "HGAT-VB (eps=0)": evaluate(env_for, lambda env: make_policy(nets, 0.0), args.episodes),
        "random": evaluate(plain_env, lambda env: RandomPolicy("uav", generator=torch.Generator().manual_seed(0)),
                           args.episodes),
        "greedy heuristic": evaluate(plain_env, lambda env: GreedyCoveragePolicy(), args.episodes),
    }
    plot_metric_bars(results, out / "evaluation.png", title=f"UAV recon, N=20, {args.episodes} episodes")
    rollout_gif(make_env(cfg, nets, num_envs=1, seed=7), make_policy(nets, 0.0), out / "episode.gif")

    (out / "results.json").write_text(json.dumps({"results": results, "counters": summary["counters"],
                                                  "config": summary["config"], "versions": versions()}, indent=2))
    print(f"\n{'policy':<20}{'coverage':>10}{'fairness':>10}{'energy':>10}")
    for name, res in results.items():
        print(f"{name:<20}" + "".join(f"{res[m]['mean']:>10.3f}" for m in ("coverage", "fairness", "energy")))
    print(f"\nwrote {out}/results.json, training.png, evaluation.png, episode.gif")


if __name__ == "__main__":
    main()
