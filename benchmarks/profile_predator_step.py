"""Where one predator–prey acting step spends its time, at 5 v 5 and 1,000 v 1,000 (issue #22's per-agent cost).

The step of ``benchmarks/predator_prey_scaling.py``'s cost: a checkpoint's greedy predators, flee-nearest prey and
the env step, on ``max(1, 1000 // (2n))`` worlds of n v n at constant density, no grad. Each stage's CPU time
(``time.process_time``) per agent (both sides), median over steps after warm-up:

- ``predator neighbours``: the network's neighbour rule (the sparse path; at small n the masks come with the data);
- ``predator encoders``, ``predator observation HGAT``, ``predator communication HGAT``, ``predator recurrent``:
  forward hooks on those modules of the predator network;
- ``predator rest``: the rest of the predator forward (egocentric features, each pair's relative features, the
  action choice, the TensorDict);
- ``prey heuristic`` and ``env step``.

And the predator forward's top operators by self CPU time (``torch.profiler``), the edges per predator, and
``predator_prey_scaling.py``'s per-agent acting and update costs. The machine's speed drifts (the same step takes
up to 1.5× longer for a minute), so the sizes run in ``--repeats`` interleaved rounds and each figure is the median
over rounds, each ratio the median of the rounds' ratios.

``python benchmarks/profile_predator_step.py --checkpoint PT [--sizes 5 1000] [--steps 12] [--repeats 3] [--edge-impl gather]
[--out benchmarks/results/predator_prey_scaling/profile_predator_step]`` writes OUT.json and OUT.md with the
command, the machine (lscpu model, cores, load) and the versions.
"""
from __future__ import annotations

import argparse
import json
import statistics
import sys
import time
from collections import defaultdict
from pathlib import Path

import torch
from torch.profiler import profile

ROOT = Path(__file__).resolve().parents[1]
if str(ROOT) not in sys.path:  # run as a script from anywhere
    sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(ROOT / "benchmarks"))

from predator_prey_scaling import against_flee, cost, machine, world  # noqa: E402

from torchrl_hgat.bookkeeping import seed_everything, versions  # noqa: E402
from torchrl_hgat.modules.hgat import HGATLayer  # noqa: E402

MODULE_STAGES = {"encoders": "predator encoders", "obs": "predator observation HGAT",
                 "comm": "predator communication HGAT", "recurrent": "predator recurrent"}


class TimedRule:
    """A neighbour rule that adds its CPU time to ``times["predator neighbours"]`` and counts its edges."""

    def __init__(self, rule, times: dict, edges: dict):
        self.rule, self.times, self.edges = rule, times, edges
        self.in_keys, self.mask_keys = rule.in_keys, rule.mask_keys

    def __call__(self, tensors, keys=None):
        start = time.process_time()
        out = self.rule(tensors) if keys is None else self.rule(tensors, keys)
        self.times["predator neighbours"] += time.process_time() - start
        for key, e in out.items():
            self.edges[key] = len(e)
        return out


def time_modules(core, times: dict) -> None:
    """Forward hooks that add each of ``core``'s :data:`MODULE_STAGES` modules' CPU time to ``times``."""
    for name, stage in MODULE_STAGES.items():
        module = getattr(core, name, None)
        if module is None:
            continue
        starts = []
        module.register_forward_pre_hook(lambda m, args, s=starts: s.append(time.process_time()))
        module.register_forward_hook(lambda m, args, out, s=starts, st=stage: times.__setitem__(
            st, times[st] + time.process_time() - s.pop()))


def profile_size(checkpoint: str, n: int, steps: int, edge_impl: str = "auto") -> dict:
    seed_everything(0)
    worlds = max(1, 1000 // (2 * n))
    _, _, nets, env, policy = against_flee(checkpoint, [*world(n), f"env.num_envs={worlds}"])
    predators, prey = policy[0], policy[1]
    network = nets["predator"]
    if edge_impl != "auto":
        for layer in network.modules():
            if isinstance(layer, HGATLayer):
                layer.edge_impl = edge_impl
    times, edges = defaultdict(float), {}
    time_modules(network.core, times)
    if network.neighbours is not None:
        network.neighbours = TimedRule(network.neighbours, times, edges)
    per_step = defaultdict(list)
    td = env.reset()
    with torch.no_grad():
        for step in range(steps + 2):
            times.clear()
            start = time.process_time()
            td = predators(td)
            times["predator network"] = time.process_time() - start
            start = time.process_time()
            td = prey(td)
            times["prey heuristic"] = time.process_time() - start
            start = time.process_time()
            td = env.step(td)
            times["env step"] = time.process_time() - start
            if step >= 2:
                for k, v in times.items():
                    per_step[k].append(v)
            td = env.step_mdp(td)
        with profile() as prof:
            for _ in range(4):
                predators(td.clone(False))
    agents = worlds * 2 * n
    us = {k: statistics.median(v) / agents * 1e6 for k, v in per_step.items()}
    inner = sum(us.get(s, 0.0) for s in ["predator neighbours", *MODULE_STAGES.values()])
    stages = {s: us.get(s, 0.0) for s in ["predator neighbours", *MODULE_STAGES.values()]}
    stages["predator rest"] = us["predator network"] - inner
    stages["prey heuristic"], stages["env step"] = us["prey heuristic"], us["env step"]
    ops = sorted(prof.key_averages(), key=lambda e: e.self_cpu_time_total, reverse=True)
    total = sum(e.self_cpu_time_total for e in ops)
    return {"n": n, "worlds": worlds, "agents": agents, "steps": steps,
            "edges_per_predator": {"/".join(k): e / (worlds * n) for k, e in edges.items() if k[0] == "predator"},
            "us_per_agent": stages, "total_us_per_agent": sum(stages.values()),
            "top_ops": [{"op": e.key, "self_cpu_share": e.self_cpu_time_total / total, "calls": e.count / 4}
                        for e in ops[:12]]}


def run(checkpoint: str, sizes: list[int], steps: int, edge_impl: str, repeats: int) -> dict:
    """``repeats`` rounds over ``sizes`` (interleaved, so that a slow spell of the machine hits every size): each
    size's :func:`profile_size` and ``predator_prey_scaling.cost`` (the acting step as that script times it, and
    the update); ``{"repeats": [[row per size]], "sizes": [median row per size], "ratios": {metric: [per round]}}``
    with the ratios of the last size to the first."""
    rounds = []
    for _ in range(repeats):
        rows = []
        for n in sizes:
            row = profile_size(checkpoint, n, steps, edge_impl)
            row["cost"] = cost(checkpoint, n)
            rows.append(row)
        rounds.append(rows)
    medians = []
    for i, first in enumerate(rounds[0]):
        rows = [r[i] for r in rounds]
        medians.append({**first, "us_per_agent": {s: statistics.median(r["us_per_agent"][s] for r in rows)
                                                  for s in first["us_per_agent"]},
                        "total_us_per_agent": statistics.median(r["total_us_per_agent"] for r in rows),
                        "cost": {k: statistics.median(r["cost"][k] for r in rows) for k in first["cost"]
                                 if k.endswith(("agent", "sample"))}})
    metrics = {"step by stages": lambda r: r["total_us_per_agent"],
               "acting (predator_prey_scaling)": lambda r: r["cost"]["decision_us_per_agent"],
               "update (predator_prey_scaling)": lambda r: r["cost"]["update_us_per_agent_sample"]}
    ratios = {name: [get(r[-1]) / get(r[0]) for r in rounds] for name, get in metrics.items()}
    return {"repeats": rounds, "sizes": medians, "ratios": ratios}


def markdown(result: dict) -> str:
    rows = result["sizes"]
    lines = [f"# One predator–prey acting step by stage ({result['threads']} thread)", "",
             f"Command: `{result['command']}`", "", f"Machine: {result['machine']['lscpu_model']}, "
             f"{result['machine']['cpus']} cores, load {result['machine']['load_average'][0]:.2f}", "",
             f"CPU µs per agent (both sides), median over steps, then over {len(result['repeats'])} rounds:", "",
             "| stage | " + " | ".join(f"{r['n']} v {r['n']}" for r in rows) + " | ratio |",
             "|---" * (len(rows) + 2) + "|"]
    for stage in rows[0]["us_per_agent"]:
        values = [r["us_per_agent"][stage] for r in rows]
        ratio = f"{values[-1] / values[0]:.2f}" if values[0] > 0.05 else "–"
        lines.append(f"| {stage} | " + " | ".join(f"{v:.2f}" for v in values) + f" | {ratio} |")
    totals = [r["total_us_per_agent"] for r in rows]
    lines.append("| **total** | " + " | ".join(f"**{v:.2f}**" for v in totals) + f" | **{totals[-1] / totals[0]:.2f}** |")
    lines += ["", f"Ratio {rows[-1]['n']} v {rows[-1]['n']} / {rows[0]['n']} v {rows[0]['n']} per agent, each round "
                  "(median):", ""]
    lines += [f"- {name}: " + ", ".join(f"{v:.2f}" for v in values) + f" ({statistics.median(values):.2f})"
              for name, values in result["ratios"].items()]
    for r in rows:
        if r["edges_per_predator"]:
            lines += ["", f"Edges per predator at {r['n']} v {r['n']}: "
                      + ", ".join(f"{k} {v:.1f}" for k, v in r["edges_per_predator"].items())]
        lines += ["", f"Predator forward's top operators at {r['n']} v {r['n']} (share of self CPU time, calls per "
                      "forward, first round): " + ", ".join(f"{o['op']} {o['self_cpu_share']:.0%} ({o['calls']:.0f})"
                                                            for o in r["top_ops"][:8])]
    return "\n".join(lines) + "\n"


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--checkpoint", required=True, help="a predator-prey checkpoint")
    p.add_argument("--sizes", type=int, nargs="+", default=[5, 1000])
    p.add_argument("--steps", type=int, default=12)
    p.add_argument("--repeats", type=int, default=3, help="rounds over the sizes, interleaved")
    p.add_argument("--edge-impl", default="auto", choices=("auto", "gather", "csr"),
                   help="the predator network's edge-attention kernel (HGATLayer.edge_impl; auto: its default)")
    p.add_argument("--threads", type=int, default=1)
    p.add_argument("--out", default="benchmarks/results/predator_prey_scaling/profile_predator_step")
    args = p.parse_args()
    if not Path(args.checkpoint).is_file():
        p.error(f"--checkpoint {args.checkpoint}: no such file")
    if any(n < 1 for n in args.sizes):
        p.error(f"--sizes must be >= 1, got {args.sizes}")
    if args.repeats < 1 or args.steps < 1:
        p.error(f"--repeats and --steps must be >= 1, got {args.repeats} and {args.steps}")
    torch.set_num_threads(args.threads)
    result = {"command": "python benchmarks/profile_predator_step.py " + " ".join(sys.argv[1:]),
              "threads": args.threads, "checkpoint": args.checkpoint, "edge_impl": args.edge_impl,
              **run(args.checkpoint, args.sizes, args.steps, args.edge_impl, args.repeats), "machine": machine(),
              "versions": versions()}
    out = Path(args.out)
    out.parent.mkdir(parents=True, exist_ok=True)
    out.with_suffix(".json").write_text(json.dumps(result, indent=2))
    out.with_suffix(".md").write_text(markdown(result))
    print(markdown(result))


if __name__ == "__main__":
    main()
