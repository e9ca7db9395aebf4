"""HGAT-VB and TorchRL's MAPPO on VMAS discovery, then both evaluated at twice the number of agents.

    python examples/vmas_discovery.py [--frames 64000] [--out outputs/vmas_discovery]

VMAS's ``discovery`` scenario (5 agents find 7 targets; a covered target leaves) in the project's entity layout
(``env=vmas``, :class:`~torchrl_hgat.envs.VmasEntityEnv`). Both methods train for ``--frames`` frames at their
own defaults with the same batches and seed; each checkpoint is then evaluated over seeded episodes with 5 and with
10 agents.
HGAT's networks do not depend on the number of agents, so its policy runs at 10 unchanged; MAPPO's centralised
critic reads every agent's observation, so its checkpoint is refused at another size, with the reason.
"""
from __future__ import annotations

import argparse
import json
from pathlib import Path

from torchrl_hgat.cli import main as cli
from torchrl_hgat.config import parse_overrides
from torchrl_hgat.train import train


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--frames", type=int, default=64_000, help="training frames of each method (multiple of 3200)")
    parser.add_argument("--episodes", type=int, default=64, help="evaluation episodes at each size")
    parser.add_argument("--out", default="outputs/vmas_discovery")
    args = parser.parse_args()
    out = Path(args.out)
    results = {}
    for algo in ("hgat_vb", "mappo"):
        cfg = parse_overrides([
            "env=vmas", "env.scenario=discovery", "env.n_agents=5", "env.n_targets=7", f"algo={algo}",
            "env.num_envs=32", "model.hidden=64", "model.dtype=fp32", "training.frames_per_batch=3200",
            f"training.total_frames={args.frames}", "training.eval_episodes=0", "training.threads=2",
            f"training.out_dir={out / algo}", "training.checkpoint_every=0"])
        print(f"training {algo} on VMAS discovery for {args.frames} frames ...")
        checkpoint = train(cfg)["checkpoint"]
        for n_agents in (5, 10):
            result = out / f"{algo}_at{n_agents}.json"
            code = cli(["evaluate", "--checkpoint", str(checkpoint), "--episodes", str(args.episodes),
                        "--epsilon", "0", "--out", str(result), f"env.n_agents={n_agents}"])
            covered = json.loads(result.read_text())["metrics"]["covered"]["mean"] if code == 0 else None
            results[f"{algo} at {n_agents} agents"] = covered
    print("\nfraction of the 7 targets found per episode (greedy / sampled from pi):")
    for name, covered in results.items():
        print(f"  {name:<22} {'cannot run (its input size is fixed)' if covered is None else f'{covered:.3f}'}")


if __name__ == "__main__":
    main()
