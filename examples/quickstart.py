"""The main job: a short HGAT-VB training on UAV recon, then an evaluation next to random and greedy policies.

    python examples/quickstart.py [--frames 320000] [--out outputs/quickstart]

Trains for ``--frames`` frames (a frame = one world-step) on the paper's world (20 UAVs, 120 PoIs, T = 100)
with a small fp32 network, a fixed seed and 2 torch threads (the thread count changes the order of float
sums), so the result is the same wherever it runs on a CPU of the same kind (another instruction set may
differ in the last digits); only the time it takes varies. It then evaluates the policy over 64 seeded episodes under the paper's protocol (epsilon = 0.3)
and greedily (epsilon = 0), next to the random policy and the greedy coverage heuristic, and writes to
``--out``: ``results.json``, ``training.png``, ``evaluation.png`` and ``episode.gif`` (one greedy episode).
A few minutes of CPU training beat the random policy's coverage; the paper's figures need far longer runs
(see benchmarks/README.md). The expected result is committed in ``benchmarks/results/quickstart.json``.
"""
from __future__ import annotations

import argparse
import json
import shlex
import sys
from pathlib import Path

import torch

from torchrl_hgat.algorithms import get_algorithm
from torchrl_hgat.bookkeeping import versions
from torchrl_hgat.checkpoint import load_checkpoint, load_networks
from torchrl_hgat.config import parse_overrides
from torchrl_hgat.evaluation import evaluate
from torchrl_hgat.heuristics import GreedyCoveragePolicy, RandomPolicy
from torchrl_hgat.plots import plot_metric_bars, plot_training, read_history, rollout_gif
from torchrl_hgat.train import train

# Measured with this script on an idle 2-core Intel Xeon (AVX512, no AMX), 2 torch threads: training frames
# per second, and seconds for the start, the evaluation and the GIF (benchmarks/results/quickstart.json).
REFERENCE_FRAMES_PER_SECOND = 1800
REFERENCE_EVAL_SECONDS = 15


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--frames", type=int, default=320_000, help="training frames (a multiple of 3200)")
    parser.add_argument("--out", default="outputs/quickstart", help="output folder")
    parser.add_argument("--episodes", type=int, default=64, help="evaluation episodes per policy")
    args = parser.parse_args()
    if args.frames < 3200 or args.frames % 3200:
        parser.error(f"--frames must be a positive multiple of 3200, got {args.frames}")
    out = Path(args.out)

    # 32 worlds x 100 timeslots per batch, 32 updates per batch; epsilon 0.9 -> 0.3 over the first 100K frames.
    cfg = parse_overrides([
        "env.num_envs=32", "model.hidden=64", "model.dtype=fp32", "training.seed=0", "training.threads=2",
        "training.frames_per_batch=3200", "training.updates_per_batch=32", f"training.total_frames={args.frames}",
        "training.warmup_frames=3200", "algo.eps_decay_frames=100000",
        f"training.out_dir={out / 'run'}", "training.checkpoint_every=0", "training.eval_episodes=0",
    ])
    expected = args.frames / REFERENCE_FRAMES_PER_SECOND + REFERENCE_EVAL_SECONDS
    print(f"training HGAT-VB on UAV recon for {args.frames} frames: about {expected / 60:.1f} min on an idle "
          f"2-core CPU, longer on a busy or slower one (the result does not depend on it)")
    summary = train(cfg)
    plot_training({"HGAT-VB": read_history(summary["history"])}, out / "training.png")
    fps = summary["counters"]["frames"] / summary["counters"]["train_seconds"]
    if fps < 0.6 * REFERENCE_FRAMES_PER_SECOND:
        print(f"warning: this machine trained {fps:.0f} frames/s, {REFERENCE_FRAMES_PER_SECOND / fps:.1f}x slower than "
              f"the reference ({REFERENCE_FRAMES_PER_SECOND} frames/s); the result is the same, it only takes longer",
              file=sys.stderr)

    algo = get_algorithm(cfg)
    nets = load_networks(load_checkpoint(summary["checkpoint"]), cfg.env.make(num_envs=1))
    env_for = lambda n, c: algo.make_env(nets, num_envs=n, seed=1000 + c)  # noqa: E731
    plain_env = lambda n, c: cfg.env.make(num_envs=n, seed=1000 + c)  # noqa: E731
    policies = {
        "HGAT-VB (eps=0.3)": (env_for, lambda env: algo.policy(nets, 0.3)),
        "HGAT-VB (eps=0)": (env_for, lambda env: algo.policy(nets, 0.0)),
        "random": (plain_env, lambda env: RandomPolicy("uav", generator=torch.Generator().manual_seed(0))),
        "greedy heuristic": (plain_env, lambda env: GreedyCoveragePolicy()),
    }
    results = {name: evaluate(make_env, make_policy, args.episodes, seed=1000, progress=f"evaluating {name}")
               for name, (make_env, make_policy) in policies.items()}
    plot_metric_bars(results, out / "evaluation.png", title=f"UAV recon, N=20, {args.episodes} episodes")
    print("writing one greedy episode to episode.gif ...")
    rollout_gif(algo.make_env(nets, num_envs=1, seed=7), algo.policy(nets, 0.0), out / "episode.gif")

    (out / "results.json").write_text(json.dumps({
        "command": "python " + " ".join(shlex.quote(a) for a in sys.argv), "results": results,
        "counters": summary["counters"], "config": summary["config"], "versions": versions()}, indent=2))
    print(f"\n{'policy':<20}{'coverage':>10}{'fairness':>10}{'energy':>10}")
    for name, res in results.items():
        print(f"{name:<20}" + "".join(f"{res[m]['mean']:>10.3f}" for m in ("coverage", "fairness", "energy")))
    print(f"\ntrained {summary['counters']['frames']} frames in {summary['counters']['train_seconds'] / 60:.1f} min; "
          f"wrote {out}/results.json, training.png, evaluation.png, episode.gif")


if __name__ == "__main__":
    main()
