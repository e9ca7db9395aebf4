"""Predator–prey from 5 v 5 to 1,000 v 1,000 at constant density: transfer quality and per-agent cost.

For n in --sizes (agents per side) the world is ``n`` predators and ``n`` prey in a square of side
``100·sqrt(n / 5)`` (the paper's 5 v 5 in 100 × 100; ranges, speeds and episode length as Table 2). Above
``(P + Q)² = 2^18`` agents the env emits no masks (``env.masks=auto``) and the networks and the heuristics rebuild
the neighbours from the states.

- quality: the score S (eq. 8; higher: the predators catch more, sooner) of each predator policy against
  flee-nearest prey (``heuristic``), and the fraction of prey caught by the episode's end (S is 0 when one prey
  escapes; this says how many did), over seeded episodes (fewer at larger n): every ``--checkpoint LABEL=PT``
  (its predator network, greedy) and the chase-nearest heuristic;
- cost (CPU seconds of this process, ``time.process_time``, so time spent waiting for a core on a loaded machine
  does not count): per-agent time of one acting step of each checkpoint's predators with flee-nearest prey (both policies'
  forwards and the env step, no grad), on ``max(1, 1000 // (2n))`` worlds, median over steps after warm-up; and
  the per-agent-sample time of one update of its predator loss (online and target forwards, backward, Adam) on
  a minibatch of ``max(1, 1280 // n)`` transitions, from the checkpoint's algorithm.

``python -m benchmarks.predator_prey_scaling --checkpoint absolute=A.pt egocentric=B.pt [--sizes 5 100 1000]
[--episodes 64] [--out benchmarks/results/predator_prey_scaling/predator_prey_scaling]`` writes OUT.json, OUT.md
and OUT.png, with the command and the machine block.
"""
from __future__ import annotations

import argparse
import math
import statistics
import sys
import time
from pathlib import Path

import torch
from tensordict.nn import TensorDictSequential

from benchmarks.common import command, machine, predator_prey_world as world, update_seconds, write_json
from torchrl_hgat.algorithms import get_algorithm
from torchrl_hgat.bookkeeping import seed_everything
from torchrl_hgat.checkpoint import checkpoint_config, load_checkpoint, load_networks
from torchrl_hgat.config import parse_overrides
from torchrl_hgat.heuristics import predator_prey_heuristic
from torchrl_hgat.tournament import tournament

SIZES = (5, 100, 1000)


def episodes_at(n: int, episodes_at_5: int) -> int:
    """Fewer episodes in larger worlds, as ``sqrt(5 / n)``, at least 4 (64 at 5 v 5: 14 at 100 v 100, 5 at 1,000)."""
    return episodes_at_5 if n <= 5 else max(4, round(episodes_at_5 * math.sqrt(5 / n)))


def quality(checkpoints: dict[str, str], n: int, episodes: int) -> dict:
    """``{"score": {predator label: {"mean", "std", "n"}}, "caught": (the same), "masks"}``: each predator policy
    against flee-nearest prey."""
    sides = [f"{label}={path}" for label, path in checkpoints.items()] + ["heuristic"]
    result = tournament(sides, ["heuristic"], episodes, epsilon=0.0, env_overrides=world(n), chunk=min(episodes, 16))
    masks = parse_overrides(["env=predator_prey", *world(n)]).env.make(num_envs=1).masks  # "auto" resolved
    return {metric: {label: row["heuristic"] for label, row in result[key].items()}
            for metric, key in (("score", "scores"), ("caught", "caught"))} | {"masks": masks}


def against_flee(checkpoint: str, overrides: list[str], seed: int = 0):
    """``(cfg, algorithm, nets, env, policy)``: ``checkpoint``'s config with ``overrides`` and flee-nearest prey, its
    predator network, the env seeded ``seed``, and the greedy predators followed by the flee-nearest prey."""
    state = load_checkpoint(checkpoint)
    cfg = parse_overrides([*overrides, "training.fixed_groups=prey=flee_nearest_predator"],
                          base=checkpoint_config(state))
    algorithm = get_algorithm(cfg)
    nets = load_networks(state, cfg.env.make(num_envs=1), groups=["predator"])
    policy = TensorDictSequential(algorithm.policy(nets, 0.0), predator_prey_heuristic("prey", cfg.env))
    return cfg, algorithm, nets, algorithm.make_env(nets, seed=seed), policy


def cost(checkpoint: str, n: int, steps: int = 16, updates: int = 10) -> dict:
    """Per-agent acting and update times of ``checkpoint``'s predators against flee-nearest prey at n v n."""
    seed_everything(0)
    worlds = max(1, 1000 // (2 * n))
    _, algorithm, nets, env, policy = against_flee(checkpoint, [*world(n), f"env.num_envs={worlds}"])
    td, times = env.reset(), []
    with torch.no_grad():
        for step in range(steps + 2):
            start = time.process_time()
            td = env.step_mdp(env.step(policy(td)))
            if step >= 2:
                times.append(time.process_time() - start)
        data = env.rollout(4, policy, break_when_any_done=False).reshape(-1)
    batch = max(1, 1280 // n)
    update_times = update_seconds(algorithm, algorithm.make_loss("predator", nets["predator"]), data, "predator",
                                  batch, updates)
    return {"worlds": worlds, "minibatch": batch, "decision_us_per_agent": statistics.median(times) / (worlds * 2 * n) * 1e6,
            "update_us_per_agent_sample": statistics.median(update_times) / (batch * n) * 1e6}


def markdown(result: dict) -> str:
    labels = list(result["sizes"][0]["score"])
    lines = [f"# Predator–prey at constant density, against flee-nearest prey ({result['threads']} thread)", "",
             f"Command: `{result['command']}`", "", "Score S (mean ± std over episodes; higher: more catches, sooner):", "",
             "| n v n | episodes | masks | " + " | ".join(labels) + " |", "|---" * (len(labels) + 3) + "|"]
    for row in result["sizes"]:
        lines.append(f"| {row['n']} | {row['episodes']} | {row['masks']} | "
                     + " | ".join(f"{row['score'][k]['mean']:.3f} ± {row['score'][k]['std']:.3f}" for k in labels) + " |")
    if all("caught" in row for row in result["sizes"]):
        lines += ["", "Fraction of the prey caught by the episode's end (mean ± std over episodes):", "",
                  "| n v n | " + " | ".join(labels) + " |", "|---" * (len(labels) + 1) + "|"]
        lines += [f"| {row['n']} | " + " | ".join(f"{row['caught'][k]['mean']:.3f} ± {row['caught'][k]['std']:.3f}"
                                                  for k in labels) + " |" for row in result["sizes"]]
    lines += ["", "Per-agent cost (CPU µs; acting: both sides' policies and the env step; update: the predator loss):", "",
              "| n v n | " + " | ".join(f"{k} acting | {k} update" for k in result["checkpoints"]) + " |",
              "|---" * (2 * len(result["checkpoints"]) + 1) + "|"]
    for row in result["sizes"]:
        lines.append(f"| {row['n']} | " + " | ".join(f"{row['cost'][k]['decision_us_per_agent']:.1f} | "
                                                   f"{row['cost'][k]['update_us_per_agent_sample']:.1f}"
                                                   for k in result["checkpoints"]) + " |")
    return "\n".join(lines) + "\n"


def plot(result: dict, path: Path) -> None:
    from matplotlib.figure import Figure

    fig = Figure(figsize=(6, 4))
    ax = fig.subplots()
    sizes = [row["n"] for row in result["sizes"]]
    for label in result["sizes"][0]["score"]:
        ax.errorbar(sizes, [r["score"][label]["mean"] for r in result["sizes"]],
                    yerr=[r["score"][label]["std"] for r in result["sizes"]], marker="o", capsize=3, label=label)
    ax.set_xscale("log")
    ax.set_xlabel("predators (= prey) per world, constant density")
    ax.set_ylabel("score S against flee-nearest prey")
    ax.grid(alpha=0.3)
    ax.legend()
    fig.tight_layout()
    fig.savefig(path, dpi=120)


def parse_checkpoints(parser: argparse.ArgumentParser, items: list[str]) -> dict[str, str]:
    """``--checkpoint`` items ``LABEL=PATH`` (or ``PATH``, labelled by its stem) -> ``{label: path}``; a parser error
    for a path that is not a file."""
    checkpoints = dict(c.split("=", 1) if "=" in c else (Path(c).stem, c) for c in items)
    for label, path in checkpoints.items():
        if not Path(path).is_file():
            parser.error(f"--checkpoint {label}={path}: no such file")
    return checkpoints


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--checkpoint", nargs="+", required=True, help="LABEL=PATH of predator-prey checkpoints")
    p.add_argument("--sizes", type=int, nargs="+", default=list(SIZES))
    p.add_argument("--episodes", type=int, default=64, help="episodes at 5 v 5 (fewer at larger n)")
    p.add_argument("--threads", type=int, default=1)
    p.add_argument("--out", default="benchmarks/results/predator_prey_scaling/predator_prey_scaling")
    args = p.parse_args()
    checkpoints = parse_checkpoints(p, args.checkpoint)
    if any(n < 1 for n in args.sizes):
        p.error(f"--sizes must be >= 1, got {args.sizes}")
    torch.set_num_threads(args.threads)
    block = machine()
    rows = []
    for n in args.sizes:
        start = time.time()
        episodes = episodes_at(n, args.episodes)
        row = {"n": n, "episodes": episodes, **quality(checkpoints, n, episodes),
               "cost": {label: cost(path, n) for label, path in checkpoints.items()}}
        rows.append(row)
        print(f"{n} v {n} ({episodes} episodes, masks {row['masks']}, {time.time() - start:.0f} s): "
              + ", ".join(f"{k} {v['mean']:.3f} (caught {row['caught'][k]['mean']:.3f})"
                          for k, v in row["score"].items()), flush=True)
    result = {"command": command("predator_prey_scaling", sys.argv[1:]), "threads": args.threads,
              "checkpoints": checkpoints, "sizes": rows, "machine": block}
    out = Path(args.out)
    write_json(out.with_suffix(".json"), result)
    out.with_suffix(".md").write_text(markdown(result))
    plot(result, out.with_suffix(".png"))
    print(markdown(result))


if __name__ == "__main__":
    main()
