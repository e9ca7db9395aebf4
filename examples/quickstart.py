"""The main job: a short HGAT-VB training on UAV recon, then an evaluation next to random and greedy policies.

    python examples/quickstart.py [--frames 320000] [--out outputs/quickstart] [--resume]

Trains for ``--frames`` frames (a frame = one world-step) on the paper's world (20 UAVs, 120 PoIs, T = 100)
with a small fp32 network in the egocentric frame (``model.frame=auto``, the default), a fixed seed and one
torch thread (the thread count changes the order of float sums, and one thread keeps its speed on a machine whose
other core is busy), so the result is the same wherever it runs on a CPU of the same kind; another CPU kind
rounds some sums differently, a greedy action flips now and then, and the figures move by up to about 0.01
(benchmarks/README.md); only the time it takes varies. Ctrl-C stops it with what it has (``training.png``, the
checkpoint) and ``--resume`` goes on from there. It then evaluates the policy over 64 seeded episodes under the
paper's protocol (epsilon = 0.3) and greedily (epsilon = 0), next to the random policy and the greedy coverage
heuristic, and writes to ``--out``: ``results.json``, ``training.png``, ``evaluation.png`` and ``episode.gif``
(one greedy episode).
A few minutes of CPU training beat the random policy's coverage; the paper's figures need far longer runs
(see benchmarks/README.md). The expected result is committed in ``benchmarks/results/quickstart/quickstart.json``.
"""
from __future__ import annotations

import argparse
import json
import os
import shlex
import sys
from pathlib import Path

import torch

from torchrl_hgat.algorithms import get_algorithm
from torchrl_hgat.bookkeeping import busy_cores, versions
from torchrl_hgat.checkpoint import load_checkpoint, load_networks
from torchrl_hgat.config import parse_overrides
from torchrl_hgat.evaluation import evaluate
from torchrl_hgat.heuristics import GreedyCoveragePolicy, RandomPolicy
from torchrl_hgat.plots import plot_metric_bars, plot_training, read_history, rollout_gif
from torchrl_hgat.train import resume_config, train

# The committed run's training frames per second (benchmarks/results/quickstart/quickstart.json: one torch thread
# on a 2-core AMD EPYC, AVX2, beside two busy processes), and seconds for the start, the evaluation and the GIF.
REFERENCE_FRAMES_PER_SECOND = 270
REFERENCE_EVAL_SECONDS = 150


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--frames", type=int, default=320_000, help="training frames (a multiple of 3200)")
    parser.add_argument("--out", default="outputs/quickstart", help="output folder")
    parser.add_argument("--episodes", type=int, default=64, help="evaluation episodes per policy")
    parser.add_argument("--resume", action="store_true", help="go on from the checkpoint of an interrupted run in --out")
    args = parser.parse_args()
    if args.frames < 3200 or args.frames % 3200:
        parser.error(f"--frames must be a positive multiple of 3200, got {args.frames}")
    if args.episodes < 1:
        parser.error(f"--episodes must be >= 1, got {args.episodes}")
    out = Path(args.out)
    checkpoint = out / "run" / "checkpoint.pt"
    if args.resume and not checkpoint.is_file():
        parser.error(f"--resume: there is no checkpoint to resume at {checkpoint}")

    # 32 worlds x 100 timeslots per batch at HGAT-VB's recipe; epsilon 0.9 -> 0.3 over the first 100K frames.
    cfg = parse_overrides([
        "env.num_envs=32", "model.hidden=64", "model.dtype=fp32", "training.seed=0", "training.threads=1",
        "training.frames_per_batch=3200", f"training.total_frames={args.frames}",
        "training.warmup_frames=3200", "algo.eps_decay_frames=100000",
        f"training.out_dir={out / 'run'}", "training.checkpoint_every=1", "training.eval_episodes=0",
    ])
    if args.resume:
        cfg = parse_overrides([f"training.resume={checkpoint}", f"training.total_frames={args.frames}"],
                              base=resume_config(checkpoint))
    expected = args.frames / REFERENCE_FRAMES_PER_SECOND + REFERENCE_EVAL_SECONDS
    print(f"training HGAT-VB on UAV recon for {args.frames} frames: about {expected / 60:.1f} min on a CPU like "
          f"the reference's, other speeds elsewhere (the result does not depend on it)")
    busy = busy_cores()
    if busy is not None and busy > (os.cpu_count() or 1) - 1 + 0.5:
        print(f"warning: other processes keep {busy:.1f} of {os.cpu_count()} cores busy: this run shares its core "
              f"and takes longer (the result does not depend on it)", file=sys.stderr)
    try:
        summary = train(cfg)
    except KeyboardInterrupt:
        history = out / "run" / "history.jsonl"
        if history.is_file() and history.stat().st_size:
            plot_training({"HGAT-VB": read_history(history)}, out / "training.png")
        print(f"\nstopped: the curves so far are in {out / 'training.png'}; to go on from the last checkpoint run\n"
              f"  python examples/quickstart.py --frames {args.frames} --out {out} --resume", file=sys.stderr)
        sys.exit(130)
    plot_training({"HGAT-VB": read_history(summary["history"])}, out / "training.png")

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
