"""What predators do when they see no live prey: their moves, speed and time at the walls (issue #22).

A predator–prey policy trained at 5 v 5 scores 0 at 100 v 100 although it catches 97% of the prey there
(``predator_prey_scaling.py``): it does not find the last ones. This script rolls out each ``--checkpoint``'s
predators (greedy) and the chase-nearest heuristic against flee-nearest prey at n v n and the paper's density
(``predator_prey_scaling.world``), dense masks, and over every (world, step, predator) whose observation holds no
live prey ("blind") records:

- ``blind_fraction``: the share of all (world, step, predator) that are blind;
- ``action_shares``: the share of each of the 5 actions (+x, −x, +y, −y, none) among the blind ones;
- ``speed``: their mean speed after the step (the predators' maximum is 10);
- ``near_wall``: the share of them within 5% of the side of a wall after the step.

``python benchmarks/predator_search.py --checkpoint LABEL=PT [LABEL=PT ...] [--n 100] [--worlds 4] [--steps 100]
[--seed 1] [--out benchmarks/results/predator_prey_scaling/predator_search]`` writes OUT.json and OUT.md with the
command, the machine and the versions.
"""
from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import torch
from tensordict import TensorDictBase
from tensordict.nn import TensorDictSequential

ROOT = Path(__file__).resolve().parents[1]
for folder in (ROOT, ROOT / "benchmarks"):  # run as a script from anywhere; predator_prey_scaling beside it
    if str(folder) not in sys.path:
        sys.path.insert(0, str(folder))

from torchrl_hgat.bookkeeping import cpu_model, seed_everything, versions  # noqa: E402
from torchrl_hgat.config import parse_overrides  # noqa: E402
from torchrl_hgat.heuristics import predator_prey_heuristic  # noqa: E402
from predator_prey_scaling import against_flee, parse_checkpoints, world  # noqa: E402

ACTIONS = ("+x", "-x", "+y", "-y", "none")
WALL_BAND = 0.05  # near a wall: within this share of the side


def blind_stats(rollout: TensorDictBase, area_size: float) -> dict:
    """The statistics above from a rollout ``[B, T]`` with ``(predator, "obs_mask", prey)`` ``[B, T, P, Q]``,
    ``(predator, "action")`` ``[B, T, P]`` and ``(next, predator, state)`` ``[B, T, P, 4]``."""
    blind = ~rollout.get(("predator", "obs_mask", "prey")).any(-1)                     # [B, T, P]
    actions = rollout.get(("predator", "action"))[blind]
    state = rollout.get(("next", "predator", "state"))[blind]                          # [K, 4]
    band = WALL_BAND * area_size
    near = ((state[:, :2] < band) | (state[:, :2] > area_size - band)).any(-1)
    count = max(int(blind.sum()), 1)
    return {"blind_fraction": blind.float().mean().item(),
            "action_shares": dict(zip(ACTIONS, (torch.bincount(actions, minlength=len(ACTIONS)) / count).tolist())),
            "speed": state[:, 2:].norm(dim=-1).mean().item() if len(state) else float("nan"),
            "near_wall": near.float().mean().item() if len(state) else float("nan")}


def rollouts(checkpoints: dict[str, str], n: int, worlds: int, steps: int, seed: int) -> dict:
    """``{label: blind_stats}`` for each checkpoint's predators and ``chase_nearest``, all against flee-nearest prey
    in the same seeded worlds."""
    overrides = [*world(n), f"env.num_envs={worlds}", "env.masks=dense"]
    out = {}
    for label, path in [*checkpoints.items(), ("chase_nearest", None)]:
        seed_everything(seed)
        if path:
            cfg, _, _, env, policy = against_flee(path, overrides, seed=seed)
        else:
            cfg = parse_overrides(["env=predator_prey", *overrides])
            env = cfg.env.make(num_envs=worlds, seed=seed)
            policy = TensorDictSequential(predator_prey_heuristic("predator", cfg.env),
                                          predator_prey_heuristic("prey", cfg.env))
        with torch.no_grad():
            data = env.rollout(steps, policy, break_when_any_done=False)
        out[label] = blind_stats(data, cfg.env.area_size)
    return out


def markdown(result: dict) -> str:
    lines = [f"# Predators that see no live prey, {result['n']} v {result['n']} (flee-nearest prey)", "",
             f"Command: `{result['command']}`", "",
             "| predators | blind share | " + " | ".join(ACTIONS) + " | speed | near a wall |",
             "|---" * (len(ACTIONS) + 4) + "|"]
    for label, s in result["predators"].items():
        lines.append(f"| {label} | {s['blind_fraction']:.3f} | "
                     + " | ".join(f"{s['action_shares'][a]:.2f}" for a in ACTIONS)
                     + f" | {s['speed']:.2f} | {s['near_wall']:.3f} |")
    return "\n".join(lines) + "\n"


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--checkpoint", nargs="+", required=True, help="LABEL=PATH of predator-prey checkpoints")
    p.add_argument("--n", type=int, default=100, help="predators (= prey) per world")
    p.add_argument("--worlds", type=int, default=4)
    p.add_argument("--steps", type=int, default=100)
    p.add_argument("--seed", type=int, default=1)
    p.add_argument("--out", default="benchmarks/results/predator_prey_scaling/predator_search")
    args = p.parse_args()
    checkpoints = parse_checkpoints(p, args.checkpoint)
    for name in ("n", "worlds", "steps"):
        if getattr(args, name) < 1:
            p.error(f"--{name} must be >= 1, got {getattr(args, name)}")
    torch.set_num_threads(1)
    result = {"command": "python benchmarks/predator_search.py " + " ".join(sys.argv[1:]), "n": args.n,
              "worlds": args.worlds, "steps": args.steps, "seed": args.seed, "checkpoints": checkpoints,
              "predators": rollouts(checkpoints, args.n, args.worlds, args.steps, args.seed),
              "machine": {"lscpu_model": cpu_model()}, "versions": versions()}
    out = Path(args.out)
    out.parent.mkdir(parents=True, exist_ok=True)
    out.with_suffix(".json").write_text(json.dumps(result, indent=2))
    out.with_suffix(".md").write_text(markdown(result))
    print(markdown(result))


if __name__ == "__main__":
    main()
