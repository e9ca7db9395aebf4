"""Where learned predators lose to chase-nearest at scale: hunting the prey they see, or searching when blind.

Predators trained at 5 v 5 catch 97–100% of the prey at 100 v 100 and 1,000 v 1,000, but later than chase-nearest
(``benchmarks.predator_prey_scaling``), so their score S is lower. This script splits each ``--checkpoint``'s predators
into their two behaviours by swapping one of them for chase-nearest's, per predator and step:

- ``learned``: the checkpoint's predators (greedy);
- ``learned hunt``: the learned action where the predator observes a live prey, chase-nearest's wander where it is
  blind (keep the heading at full speed, turn back at the walls);
- ``learned search``: chase-nearest's chase (toward the nearest observed live prey) where it sees one, the
  learned action where it is blind;
- ``chase-nearest``: the heuristic throughout.

Each against flee-nearest prey at n v n and the paper's density (``benchmarks.common.predator_prey_world``), dense masks,
the same ``--worlds`` seeded worlds for every controller, one episode each (the env's 100 timeslots).
Recorded per controller and n: the score S of the episode (eq. 8; 0 when a prey survives) and the fraction of the
prey caught by its end, mean and std over the worlds.

``python -m benchmarks.predator_hybrid --checkpoint LABEL=PT [LABEL=PT ...] [--sizes 100 1000] [--worlds 8]
[--seed 1] [--out benchmarks/results/predator_prey_scaling/predator_hybrid]`` writes OUT.json and OUT.md with the
command and the machine block.
"""
from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import torch
from tensordict import TensorDictBase
from tensordict.nn import TensorDictModuleBase, TensorDictSequential

from benchmarks.common import command, machine, predator_prey_world as world, write_json
from benchmarks.predator_prey_scaling import against_flee, parse_checkpoints
from torchrl_hgat.bookkeeping import seed_everything
from torchrl_hgat.config import parse_overrides
from torchrl_hgat.heuristics import predator_prey_heuristic

CONTROLLERS = ("learned", "learned hunt", "learned search")
ACTION = ("predator", "action")


class SightSwitch(TensorDictModuleBase):
    """Predator actions ``[B, P]`` from ``sighted`` where a predator observes a live prey
    (``(predator, "obs_mask", prey)`` ``[B, P, Q]`` has a True entry), from ``blind`` elsewhere. Both run on the
    same tensordict (``sighted`` first, so the writes of a recurrent ``blind`` network, e.g. its next hidden state,
    are kept)."""

    def __init__(self, sighted: TensorDictModuleBase, blind: TensorDictModuleBase) -> None:
        super().__init__()
        self.sighted, self.blind = sighted, blind
        self.in_keys = list(dict.fromkeys([*sighted.in_keys, *blind.in_keys, ("predator", "obs_mask", "prey")]))
        self.out_keys = list(dict.fromkeys([*sighted.out_keys, *blind.out_keys]))

    def forward(self, tensordict: TensorDictBase) -> TensorDictBase:
        sees = tensordict.get(("predator", "obs_mask", "prey")).any(-1)      # [B, P]
        from_sighted = self.sighted(tensordict).get(ACTION).clone()
        from_blind = self.blind(tensordict).get(ACTION)
        tensordict.set(ACTION, torch.where(sees, from_sighted, from_blind))
        return tensordict


def first_episode(rollout: TensorDictBase) -> dict:
    """``{"score": [B], "caught": [B]}`` at the first step where each world's episode ended, from a rollout
    ``[B, T]`` with ``("next", "done")`` and ``("next", "metrics", "score" | "caught")``."""
    done = rollout.get(("next", "done")).reshape(*rollout.shape)                   # [B, T]
    if not done.any(-1).all():
        raise ValueError("a world's episode did not end within the rollout: give it the env's episode_length steps")
    end = done.float().argmax(-1, keepdim=True)                                       # [B, 1]: the first True
    return {k: rollout.get(("next", "metrics", k)).reshape(*rollout.shape).gather(-1, end).squeeze(-1)
            for k in ("score", "caught")}


def _stat(x: torch.Tensor) -> dict:
    return {"mean": x.mean().item(), "std": x.std().item() if x.numel() > 1 else 0.0, "n": x.numel()}


def play(checkpoints: dict[str, str], n: int, worlds: int, seed: int) -> dict:
    """``{controller label: {"score": stat, "caught": stat}}`` for every checkpoint's three controllers and
    chase-nearest, each in the same ``worlds`` seeded worlds of n v n against flee-nearest prey."""
    overrides = [*world(n), f"env.num_envs={worlds}", "env.masks=dense"]
    cfg = parse_overrides(["env=predator_prey", *overrides])
    chase, flee = predator_prey_heuristic("predator", cfg.env), predator_prey_heuristic("prey", cfg.env)
    cases = [("chase-nearest", None, None)]
    cases = [(f"{label} {c}", path, c) for label, path in checkpoints.items() for c in CONTROLLERS] + cases
    out = {}
    for name, path, controller in cases:
        seed_everything(seed)
        if path is None:
            env, predators = cfg.env.make(num_envs=worlds, seed=seed), chase
        else:
            _, algorithm, nets, env, _ = against_flee(path, overrides, seed=seed)
            learned = algorithm.policy(nets, 0.0)
            predators = {"learned": learned, "learned hunt": SightSwitch(learned, chase),
                         "learned search": SightSwitch(chase, learned)}[controller]
        with torch.no_grad():
            data = env.rollout(cfg.env.episode_length, TensorDictSequential(predators, flee),
                               break_when_any_done=False)
        out[name] = {k: _stat(v) for k, v in first_episode(data).items()}
    return out


def markdown(result: dict) -> str:
    lines = ["# Learned predators' hunt and search, against flee-nearest prey", "",
             f"Command: `{result['command']}`", "",
             f"Score S and the prey caught at the episode's end, mean ± std over {result['worlds']} seeded worlds "
             "(the same for every controller):", "",
             "| predators | " + " | ".join(f"S at {r['n']} v {r['n']} | caught at {r['n']}" for r in result["sizes"])
             + " |", "|---" * (1 + 2 * len(result["sizes"])) + "|"]
    for label in result["sizes"][0]["controllers"]:
        cells = []
        for row in result["sizes"]:
            c = row["controllers"][label]
            cells += [f"{c['score']['mean']:.3f} ± {c['score']['std']:.3f}", f"{c['caught']['mean']:.3f}"]
        lines.append(f"| {label} | " + " | ".join(cells) + " |")
    return "\n".join(lines) + "\n"


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--checkpoint", nargs="+", required=True, help="LABEL=PATH of predator-prey checkpoints")
    p.add_argument("--sizes", type=int, nargs="+", default=[100, 1000], help="predators (= prey) per world")
    p.add_argument("--worlds", type=int, default=8, help="seeded worlds (one episode each) per size")
    p.add_argument("--seed", type=int, default=1)
    p.add_argument("--out", default="benchmarks/results/predator_prey_scaling/predator_hybrid")
    args = p.parse_args()
    checkpoints = parse_checkpoints(p, args.checkpoint)
    if any(n < 1 for n in args.sizes):
        p.error(f"--sizes must be >= 1, got {args.sizes}")
    if args.worlds < 1:
        p.error(f"--worlds must be >= 1, got {args.worlds}")
    torch.set_num_threads(1)
    rows = []
    for n in args.sizes:
        start = time.time()
        rows.append({"n": n, "controllers": play(checkpoints, n, args.worlds, args.seed)})
        print(f"{n} v {n} ({time.time() - start:.0f} s): " + ", ".join(
            f"{k} {v['score']['mean']:.3f}" for k, v in rows[-1]["controllers"].items()), flush=True)
    result = {"command": command("predator_hybrid", sys.argv[1:]), "worlds": args.worlds, "seed": args.seed,
              "checkpoints": checkpoints, "sizes": rows, "machine": machine()}
    out = Path(args.out)
    table = markdown(result)
    write_json(out.with_suffix(".json"), result)
    out.with_suffix(".md").write_text(table)
    print(table)


if __name__ == "__main__":
    main()
