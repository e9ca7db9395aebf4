"""Both sides learn on predator–prey (HGAT-VB and HGAT-AC), then a cross-play tournament (paper Table 3).

    python examples/predator_prey.py [--frames 64000] [--out outputs/predator_prey]

Trains an HGAT-VB run and an HGAT-AC run for ``--frames`` frames each, each algorithm at its defaults (predators
and prey learning at once, each side with its own networks and optimiser; fp32 and a fixed seed, so the result does
not depend on the machine), then plays every predator policy against every prey
policy (both runs, the heuristics, random) and writes ``table.json``, ``table.md`` and ``table.png``.
"""
from __future__ import annotations

import argparse
from pathlib import Path

from torchrl_hgat.config import parse_overrides
from torchrl_hgat.tournament import markdown, tournament, write
from torchrl_hgat.train import train


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--frames", type=int, default=64_000, help="training frames of each run (a multiple of 3200)")
    parser.add_argument("--episodes", type=int, default=50, help="episodes per pair in the tournament")
    parser.add_argument("--out", default="outputs/predator_prey")
    args = parser.parse_args()
    out = Path(args.out)
    checkpoints = {}
    for algo in ("hgat_vb", "hgat_ac"):
        cfg = parse_overrides([
            "env=predator_prey", f"algo={algo}", "env.num_envs=32", "model.hidden=64", "model.dtype=fp32",
            "training.frames_per_batch=3200", f"training.total_frames={args.frames}", "algo.eps_decay_frames=50000",
            "training.eval_episodes=0", f"training.out_dir={out / algo}", "training.checkpoint_every=0"])
        print(f"training {algo} on predator-prey for {args.frames} frames ...")
        checkpoints[algo] = train(cfg)["checkpoint"]
    sides = [f"{algo}={path}" for algo, path in checkpoints.items()]
    result = tournament(predators=sides + ["heuristic", "random"], prey=sides + ["heuristic", "random"],
                        episodes=args.episodes)
    paths = write(result, out / "table.json")
    print(markdown(result) + "wrote " + ", ".join(str(p) for p in paths.values()))


if __name__ == "__main__":
    main()
