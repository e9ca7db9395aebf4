"""The main job: HGAT-VB trained at its defaults on UAV recon, evaluated next to random, greedy and the shipped policy.

    python examples/quickstart.py [--frames 112000] [--out outputs/quickstart] [--resume]

Trains HGAT-VB at its recipe (128 updates per 3,200-frame batch, lr 3e-3, a target copy every 200 updates, the
egocentric frame) for ``--frames`` frames (a frame = one world-step) on the paper's world (20 UAVs, 120 PoIs,
T = 100), epsilon 0.9 -> 0.3 over the first half of them (112,000 frames: about 20 minutes on a 2-core CPU beside
other jobs, evaluation included), at hidden 128, the width of the shipped policies (the default 256 takes about 2.6x
as long per update on a CPU). fp32, a fixed seed and one torch thread (the thread
count changes the order of float sums, and one thread keeps its speed on a machine whose other core is busy) make
the result the same wherever it runs on a CPU of the same kind; another CPU kind rounds some sums differently and
the figures move a little; only the time it takes varies. It prints how long it should take, measured on its first
batches. Ctrl-C (or SIGTERM) at any stage stops it with what it has (the checkpoint and ``training.png``; once
evaluated, ``results.json`` and ``evaluation.png``) and prints the command that goes on: ``--resume`` continues the
training or, after a finished training, goes straight to the evaluation and plots.

It then evaluates the policy over 64 seeded episodes under the paper's protocol (epsilon = 0.3) and greedily
(epsilon = 0), as ``torchrl-hgat evaluate --checkpoint`` does, next to the random policy, the greedy coverage
heuristic and the project's shipped policy for this setting (``policies/uav_recon_n20.pt``: the same settings
trained for 160,000 frames), says in one line how far the longer training goes, and writes to ``--out``:
``results.json``, ``training.png``, ``evaluation.png`` and ``episode.gif`` (one greedy episode).
"""
from __future__ import annotations

import argparse
import json
import os
import shlex
import sys
import time
from pathlib import Path

import torch

from torchrl_hgat.algorithms import get_algorithm
from torchrl_hgat.bookkeeping import busy_cores, exit_code, signals_interrupt, versions
from torchrl_hgat.checkpoint import load_checkpoint, load_networks
from torchrl_hgat.config import parse_overrides
from torchrl_hgat.evaluation import evaluate, evaluate_checkpoint
from torchrl_hgat.heuristics import GreedyCoveragePolicy, RandomPolicy
from torchrl_hgat.plots import plot_metric_bars, plot_training, read_history, rollout_gif
from torchrl_hgat.train import resume_config, train

#: the project's policy for this setting (policies/README.md)
SHIPPED = Path(__file__).resolve().parents[1] / "policies" / "uav_recon_n20.pt"
FRAMES_PER_BATCH = 3200


def evaluate_policies(checkpoint: Path, episodes: int, results: dict) -> dict:
    """Fill ``results`` with ``{name: {metric: {"mean", "std", "n"}}}`` of the trained policy at epsilon 0.3 and 0,
    random, greedy and the shipped policy at 0.3 and 0 (where it exists), every one in the same 64-world chunks
    seeded 1000 + c; returns it."""
    def checkpoint_policy(path: Path, eps: float, label: str) -> dict:
        return evaluate_checkpoint(path, episodes, epsilon=eps, seed=1000, progress=label)["metrics"]

    cfg = parse_overrides([])  # the default world (UAV recon, N = 20) of both policies
    results["HGAT-VB (eps=0.3)"] = checkpoint_policy(checkpoint, 0.3, "evaluating HGAT-VB (eps=0.3)")
    results["HGAT-VB (eps=0)"] = checkpoint_policy(checkpoint, 0.0, "evaluating HGAT-VB (eps=0)")
    for name, make in (("random", lambda env: RandomPolicy("uav", generator=torch.Generator().manual_seed(0))),
                       ("greedy heuristic", lambda env: GreedyCoveragePolicy())):
        results[name] = evaluate(lambda n, c: cfg.env.make(num_envs=n, seed=1000 + c), make, episodes, seed=1000,
                                 progress=f"evaluating {name}")
    if SHIPPED.is_file():
        for eps in (0.3, 0.0):
            name = f"shipped (eps={eps:g})"
            results[name] = checkpoint_policy(SHIPPED, eps, f"evaluating {name}")
    return results


def trained(checkpoint: Path, frames: int) -> dict | None:
    """The summary of a training in ``checkpoint``'s folder that reached ``frames`` (None where it did not): its
    ``summary.json``, or where that is missing one made from the checkpoint."""
    state = load_checkpoint(checkpoint)
    if state["counters"]["frames"] < frames:
        return None
    summary_path = checkpoint.parent / "summary.json"
    summary = json.loads(summary_path.read_text()) if summary_path.is_file() else {}
    if summary.get("counters") != state["counters"]:
        summary = {"checkpoint": str(checkpoint), "history": str(checkpoint.parent / "history.jsonl"),
                   "counters": state["counters"], "config": state["config"]}
    return summary


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--frames", type=int, default=112_000, help=f"training frames (a multiple of {FRAMES_PER_BATCH})")
    parser.add_argument("--out", default="outputs/quickstart", help="output folder")
    parser.add_argument("--episodes", type=int, default=64, help="evaluation episodes per policy")
    parser.add_argument("--resume", action="store_true", help="go on from the checkpoint of an interrupted run in --out")
    args = parser.parse_args()
    if args.frames < FRAMES_PER_BATCH or args.frames % FRAMES_PER_BATCH:
        parser.error(f"--frames must be a positive multiple of {FRAMES_PER_BATCH}, got {args.frames}")
    if args.episodes < 1:
        parser.error(f"--episodes must be >= 1, got {args.episodes}")
    out = Path(args.out)
    checkpoint = out / "run" / "checkpoint.pt"
    if args.resume and not checkpoint.is_file():
        parser.error(f"--resume: there is no checkpoint to resume at {checkpoint}")

    cfg = parse_overrides([
        "model.hidden=128", "model.dtype=fp32", "training.seed=0", "training.threads=1",
        f"training.total_frames={args.frames}", f"algo.eps_decay_frames={args.frames // 2}",
        f"training.out_dir={out / 'run'}", "training.checkpoint_every=1", "training.eval_episodes=0",
    ])
    if args.resume and trained(checkpoint, args.frames) is None:
        cfg = parse_overrides([f"training.resume={checkpoint}", f"training.total_frames={args.frames}"],
                              base=resume_config(checkpoint))
    again = shlex.join(["python", sys.argv[0], "--frames", str(args.frames), "--out", str(out),
                        *(["--episodes", str(args.episodes)] if args.episodes != 64 else []), "--resume"])
    with signals_interrupt():
        try:
            run(args, cfg, out, checkpoint)
        except KeyboardInterrupt as err:  # Ctrl-C or SIGTERM: what was written stays
            print(f"\nstopped; to go on from there run\n  {again}", file=sys.stderr)
            sys.exit(exit_code(err))


def run(args, cfg, out: Path, checkpoint: Path) -> None:
    """Train (or, resumed after a finished training, go straight on), then evaluate, plot and write the GIF."""
    summary = trained(checkpoint, args.frames) if args.resume else None
    if summary is None:
        summary = train_stage(args, cfg, out)
    else:
        print(f"training is complete ({summary['counters']['frames']} frames in {checkpoint}): evaluating it")
    plot_training({"HGAT-VB": read_history(summary["history"])}, out / "training.png")

    print(f"evaluating the policies ({args.episodes} episodes each) ...")
    start = time.perf_counter()
    results = evaluate_policies(Path(summary["checkpoint"]), args.episodes, {})
    print("plotting evaluation.png ...")
    plot_metric_bars(results, out / "evaluation.png", title=f"UAV recon, N=20, {args.episodes} episodes")
    shipped_frames = load_checkpoint(SHIPPED)["counters"]["frames"] if SHIPPED.is_file() else None
    (out / "results.json").write_text(json.dumps({
        "command": "python " + " ".join(shlex.quote(a) for a in sys.argv), "results": results,
        "counters": summary["counters"], "shipped_frames": shipped_frames, "config": summary["config"],
        "versions": versions()}, indent=2))
    print("writing one greedy episode to episode.gif ...")
    algo = get_algorithm(cfg)
    nets = load_networks(load_checkpoint(summary["checkpoint"]), cfg.env.make(num_envs=1))
    rollout_gif(algo.make_env(nets, num_envs=1, seed=7), algo.policy(nets, 0.0), out / "episode.gif")

    print(f"\n{'policy':<20}{'coverage':>10}{'fairness':>10}{'energy':>10}")
    for name, res in results.items():
        print(f"{name:<20}" + "".join(f"{res[m]['mean']:>10.3f}" for m in ("coverage", "fairness", "energy")))
    frames = summary["counters"]["frames"]
    if shipped_frames is None:
        print(f"\nthe shipped policy {SHIPPED} is missing: it is what training longer gives (policies/README.md)")
    else:
        mine, shipped = results["HGAT-VB (eps=0)"]["coverage"]["mean"], results["shipped (eps=0)"]["coverage"]["mean"]
        print(f"\ntraining longer: the shipped policy, these settings at {shipped_frames:,} frames, covers {shipped:.3f} "
              f"at eps = 0 where this run's {frames:,} frames cover {mine:.3f} (greedy "
              f"{results['greedy heuristic']['coverage']['mean']:.3f})")
    print(f"HGAT-VB on UAV recon (n_uavs=20, n_pois=120), seed 0, evaluated over {args.episodes} episodes (seed 1000): "
          f"trained {frames} frames in {summary['counters']['train_seconds'] / 60:.1f} min, evaluated in "
          f"{(time.perf_counter() - start) / 60:.1f} min; wrote {out}/results.json, training.png, evaluation.png, "
          f"episode.gif")


def train_stage(args, cfg, out: Path) -> dict:
    """Train (resumed where ``cfg`` says so); the summary. A stop keeps the curves so far in ``training.png``."""
    print(f"training HGAT-VB on UAV recon for {args.frames} frames (the time it takes follows once two batches are "
          f"done; the evaluation and plots after it take about a minute; the result does not depend on the time)")
    busy = busy_cores()
    if busy is not None and busy > (os.cpu_count() or 1) - 1 + 0.5:
        print(f"warning: other processes keep {busy:.1f} of {os.cpu_count()} cores busy: this run shares its core "
              f"and takes longer (the result does not depend on it)", file=sys.stderr)
    history = out / "run" / "history.jsonl"
    try:
        return train(cfg)
    except KeyboardInterrupt:
        if history.is_file() and history.stat().st_size:
            plot_training({"HGAT-VB": read_history(history)}, out / "training.png")
            print(f"\nthe curves so far are in {out / 'training.png'}", file=sys.stderr)
        raise


if __name__ == "__main__":
    main()
