"""Transfer at constant density, by frame: policies trained small, several seeds per label (e.g. the
absolute and the egocentric frame), evaluated at larger N next to the baselines.

``--task uav_recon`` (the default): UAV recon policies trained at N = 20, the paper's density at every size (6 PoIs
per UAV, area 200·sqrt(N/20)), metric coverage, next to the greedy heuristic and random. ``--task vmas_discovery``:
VMAS discovery policies trained at 5 agents, VMAS's density at every size (1.4 N targets that do not respawn, half
side sqrt(N/5); ``env.pairwise=auto`` vectorises VMAS's pairwise passes at 1,000), metric ``covered`` (the fraction
of targets found), next to random. Each case is one
``torchrl-hgat evaluate`` subprocess (``--chunk`` worlds at a time) whose JSON lands in ``OUT/evals/`` and is
skipped when it exists, so a stopped run resumes. Episodes fall with N (``--episodes`` at N = 20, then
``max(1, E·40/N)``: 64, 25, 2, 1 at 20, 100, 1,000, 10,000). A label's cell is the mean over its checkpoints
(seeds) of each one's mean metric, with the spread over seeds; ``kept`` is that mean over the label's own
mean at the smallest N at the same epsilon. Every case runs with ``env.masks=auto``: dense masks at small N, neighbour lists
from the states above (the networks and the greedy heuristic act the same on both).

``python -m benchmarks.frame_transfer --checkpoint absolute=A0.pt absolute=A1.pt egocentric=E0.pt egocentric=E1.pt
[--task uav_recon] [--sizes 20 100 1000 10000] [--epsilons 0 0.3] [--episodes 64] [--workers 2] [--out DIR]`` writes
``DIR/transfer.json``, ``transfer.md`` and ``transfer.png``.
"""
from __future__ import annotations

import argparse
import json
import statistics
import sys
from dataclasses import dataclass
from pathlib import Path
from typing import Callable

from benchmarks.common import at_end, command, machine, uav_world, vmas_discovery_world, write_json
from torchrl_hgat.experiments.launch import CLI, run_pool, run_python


@dataclass(frozen=True)
class Task:
    """What a transfer table evaluates: the env overrides at N, the metric, the baselines, the plot's labels, and
    the env's name that a baseline names (a checkpoint has its own)."""

    world: Callable[[int], list[str]]
    metric: str
    baselines: tuple[str, ...]
    axis: str
    title: str
    env: tuple[str, ...] = ()


def vmas_world(n: int) -> list[str]:
    """VMAS discovery at ``n`` agents and VMAS's density (the worlds at once are ``--chunk``'s)."""
    return [o for o in vmas_discovery_world(n) if not o.startswith(("env=", "env.num_envs="))]


TASKS = {"uav_recon": Task(uav_world, "coverage", ("random", "greedy"), "N (UAVs; 6N PoIs, constant density)",
                           "Policies trained at N = 20, run at N"),
         "vmas_discovery": Task(vmas_world, "covered", ("random",), "N (agents; 1.4N targets, constant density)",
                                "Policies trained at N = 5, run at N", ("env=vmas",))}


def episodes_at(n: int, episodes_at_20: int) -> int:
    """Episodes of a case at ``n`` agents: ``episodes_at_20`` up to 40, fewer at larger N (at least one)."""
    return max(1, min(episodes_at_20, episodes_at_20 * 40 // n))


def parse_checkpoints(items: list[str]) -> dict[str, list[Path]]:
    """``["absolute=a0.pt", "absolute=a1.pt", ...]`` -> ``{"absolute": [a0.pt, a1.pt], ...}`` (order kept)."""
    labels: dict[str, list[Path]] = {}
    for item in items:
        label, sep, path = item.partition("=")
        if not sep or not label or not path:
            raise SystemExit(f"--checkpoint items are LABEL=PATH, got {item!r}")
        labels.setdefault(label, []).append(Path(path))
    return labels


def cases(labels: dict[str, list[Path]], sizes, epsilons, episodes_at_20: int, evals: Path,
          baselines=TASKS["uav_recon"].baselines) -> list:
    """Every case ``(name, policy args, epsilon, n, episodes, json path)``: each checkpoint at each size and
    epsilon; each of ``baselines`` at each size, at epsilon 0."""
    out = []
    for n in sizes:
        k = episodes_at(n, episodes_at_20)
        for label, paths in labels.items():
            for seed, path in enumerate(paths):
                for eps in epsilons:
                    name = f"{label}_{seed}_n{n}_eps{eps:g}"
                    out.append((name, ["--checkpoint", str(path)], eps, n, k, evals / f"{name}.json"))
        for baseline in baselines:
            name = f"{baseline}_n{n}_eps0"
            out.append((name, ["--baseline", baseline], 0.0, n, k, evals / f"{name}.json"))
    return out


def evaluate(all_cases: list, workers: int, seed: int, task: Task = TASKS["uav_recon"]) -> dict[str, str]:
    """Run the cases whose JSON is missing, ``workers`` subprocesses at a time (0: one after the other)."""
    def job(case):
        name, policy, eps, n, k, path = case
        env = task.env if policy[0] == "--baseline" else ()
        argv = [*CLI, "evaluate", *policy, "--episodes", str(k), "--epsilon", str(eps), "--seed", str(seed),
                "--chunk", str(max(1, 1000 // n)), "--out", str(path), *env, *task.world(n), "env.masks=auto"]
        return name, f" ({k} episodes)", lambda: run_python(argv, path.with_suffix(".log"))

    pending = [case for case in all_cases if not case[-1].exists()]
    print(f"evaluating {len(pending)} of {len(all_cases)} cases", flush=True)
    return run_pool([job(case) for case in pending], workers, "evaluating")


def table(labels: dict[str, list[Path]], all_cases: list, sizes, epsilons, task: Task = TASKS["uav_recon"]
          ) -> list[dict]:
    """One row per (policy, epsilon, N): the mean over seeds of the cases' mean ``task.metric`` (``value``), the
    spread over seeds (std; 0 with one seed), the mean episode std, and ``kept`` (over the policy's own mean at the
    smallest N)."""
    read = {case[0]: json.loads(case[-1].read_text()) for case in all_cases if case[-1].exists()}
    rows = []
    policies = [(label, len(paths)) for label, paths in labels.items()] + [(b, 1) for b in reversed(task.baselines)]
    for label, n_seeds in policies:
        for eps in (epsilons if label in labels else (0.0,)):
            base = None
            for n in sizes:
                names = ([f"{label}_{s}_n{n}_eps{eps:g}" for s in range(n_seeds)] if label in labels
                         else [f"{label}_n{n}_eps0"])
                found = [read[name]["metrics"] for name in names if name in read]
                if not found:
                    continue
                means = [m[task.metric]["mean"] for m in found]
                row = {"policy": label, "epsilon": eps, "n": n, "seeds": len(found),
                       "episodes": read[names[0]]["episodes"] if names[0] in read else None,
                       "value": statistics.fmean(means), "seed_spread": statistics.pstdev(means),
                       "episode_std": statistics.fmean(m[task.metric]["std"] for m in found),
                       "per_seed": means}
                base = row["value"] if n == min(sizes) else base
                row["kept"] = row["value"] / base if base else None
                rows.append(row)
    return rows


def markdown(rows: list[dict], sizes, cmd: str, metric: str = "coverage") -> str:
    lines = ["# Transfer at constant density, by frame", "", f"Command: `{cmd}`", "",
             f"{metric.capitalize()}: mean over seeds of each policy's mean over seeded episodes (± spread over seeds);"
             f" in brackets the share of the policy's own {metric} at N = {sizes[0]:,} at the same epsilon.", "",
             "| policy | ε | " + " | ".join(f"N = {n:,}" for n in sizes) + " |",
             "| --- | --- | " + " | ".join("---" for _ in sizes) + " |"]
    keys = list(dict.fromkeys((r["policy"], r["epsilon"]) for r in rows))
    for policy, eps in keys:
        cells = []
        for n in sizes:
            r = next((r for r in rows if (r["policy"], r["epsilon"], r["n"]) == (policy, eps, n)), None)
            cells.append("not run" if r is None else f"{r['value']:.3f} ± {r['seed_spread']:.3f}"
                         + (f" ({100 * r['kept']:.0f}%)" if n != sizes[0] and r["kept"] else ""))
        lines.append(f"| {policy} | {eps:g} | " + " | ".join(cells) + " |")
    lines.append("")
    lines.append("Episodes per case: " + ", ".join(f"{next(r['episodes'] for r in rows if r['n'] == n)} at N = "
                                                   f"{n:,}" for n in sizes if any(r["n"] == n for r in rows)))
    return "\n".join(lines) + "\n"


def plot(rows: list[dict], path: Path, task: Task = TASKS["uav_recon"]) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.ticker import NullFormatter, ScalarFormatter

    fig, ax = plt.subplots(figsize=(9, 4.5))
    keys = list(dict.fromkeys((r["policy"], r["epsilon"]) for r in rows))
    for policy, eps in keys:
        sel = [r for r in rows if (r["policy"], r["epsilon"]) == (policy, eps)]
        style = "--" if policy in task.baselines else ("-" if eps == 0 else ":")
        ax.errorbar([r["n"] for r in sel], [r["value"] for r in sel], [r["seed_spread"] for r in sel],
                    fmt="o" + style, capsize=3, label=f"{policy}, ε = {eps:g}")
    sizes = sorted({r["n"] for r in rows})
    ax.set_xscale("log")
    ax.set_xticks(sizes)
    ax.xaxis.set_major_formatter(ScalarFormatter())
    ax.xaxis.set_minor_formatter(NullFormatter())
    ax.set_xlabel(task.axis)
    ax.set_ylabel(task.metric)
    ax.set_title(task.title)
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8, loc="center left", bbox_to_anchor=(1.01, 0.5))
    fig.tight_layout()
    fig.savefig(path, dpi=100)


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--checkpoint", nargs="+", required=True, metavar="LABEL=PATH",
                   help="policies trained small (N = 20; 5 on VMAS discovery); a label given more than once holds "
                        "its seeds")
    p.add_argument("--task", choices=sorted(TASKS), default="uav_recon", help="the env, metric and baselines")
    p.add_argument("--sizes", type=int, nargs="+", default=[20, 100, 1000, 10000])
    p.add_argument("--epsilons", type=float, nargs="+", default=[0.0, 0.3])
    p.add_argument("--episodes", type=int, default=64, help="episodes at N <= 40 (fewer at larger N)")
    p.add_argument("--seed", type=int, default=1000, help="seed of the evaluation worlds")
    p.add_argument("--workers", type=int, default=2, help="evaluations at once (one thread each)")
    p.add_argument("--out", default="benchmarks/results/egocentric/transfer")
    args = p.parse_args(argv)
    sizes = sorted(args.sizes)
    labels = parse_checkpoints(args.checkpoint)
    missing = [str(path) for paths in labels.values() for path in paths if not path.exists()]
    if missing:
        raise SystemExit(f"--checkpoint: no such file {', '.join(missing)}")
    out = Path(args.out)
    block = machine()
    task = TASKS[args.task]
    all_cases = cases(labels, sizes, args.epsilons, args.episodes, out / "evals", task.baselines)
    failed = evaluate(all_cases, args.workers, args.seed, task)
    rows = table(labels, all_cases, sizes, args.epsilons, task)
    cmd = command("frame_transfer", sys.argv[1:] if argv is None else argv)
    result = {"command": cmd, "machine": at_end(block), "task": args.task, "metric": task.metric, "checkpoints": {k: [str(p) for p in v] for k, v in labels.items()},
              "rows": rows, "failed": failed}
    write_json(out / "transfer.json", result)
    (out / "transfer.md").write_text(markdown(rows, sizes, cmd, task.metric))
    plot(rows, out / "transfer.png", task)
    print((out / "transfer.md").read_text())
    for name, failure in failed.items():
        print(f"FAILED {name}: {failure}", file=sys.stderr)
    return 1 if failed else 0


if __name__ == "__main__":
    sys.exit(main())
