"""Both sides learn on predator–prey (HGAT-VB and HGAT-AC), then a cross-play tournament (paper Table 3).

    python examples/predator_prey.py [--minutes 2] [--out outputs/predator_prey]

Trains an HGAT-VB run and an HGAT-AC run for about ``--minutes`` each (predators and prey learning at
once, each side with its own networks and optimiser), then plays every predator policy against every prey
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
    parser.add_argument("--minutes", type=float, default=2.0, help="training time of each run")
    parser.add_argument("--episodes", type=int, default=50, help="episodes per pair in the tournament")
    parser.add_argument("--out", default="outputs/predator_prey")
    args = parser.parse_args()
    out = Path(args.out)
    checkpoints = {}
    for algo in ("hgat_vb", "hgat_ac"):
        cfg = parse_overrides([
            "env=predator_prey", f"algo={algo}", "env.num_envs=32", "model.hidden=64",
            "training.frames_per_batch=3200", "training.updates_per_batch=32",
            f"training.total_frames={max(6400, int(args.minutes * 60 * 500) // 3200 * 3200)}",
            f"training.time_limit_minutes={args.minutes}", "algo.eps_decay_frames=50000", "training.eval_episodes=0",
            f"training.out_dir={out / algo}", "training.checkpoint_every=0"])
        print(f"training {algo} on predator-prey for {args.minutes} min ...")
        checkpoints[algo] = train(cfg)["checkpoint"]
    sides = [f"{algo}={path}" for algo, path in checkpoints.items()]
    result = tournament(predators=sides + ["heuristic", "random"], prey=sides + ["heuristic", "random"],
                        episodes=args.episodes)
    paths = write(result, out / "table.json")
    print(markdown(result) + "wrote " + ", ".join(str(p) for p in paths.values()))


if __name__ == "__main__":
    main()
