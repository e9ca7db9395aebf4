"""VMAS discovery at growing N: where an acting step's time goes, and per-agent decision and update costs.

For each N (agents; 1.4 N targets; the world's half side sqrt(N/5), VMAS's density at its defaults of 5 agents and
7 targets in [-1, 1]²), one world, one thread, CPU time of this process (``time.process_time``, so waiting for a core
on a loaded machine does not count), medians over ``--steps`` steps after one warm-up:

- VMAS's own step (``vmas.make_env``, random discrete actions) and the number of its pairwise ``collides`` calls in
  one step (``cProfile``), which grows with the square of the entities; only up to ``--vmas-max`` agents (at 1,000
  agents a step would take minutes);
- in ``VmasEntityEnv`` with an untrained HGAT-VB Q-network (``env=vmas algo=hgat_vb``, hidden 128, fp32, the
  egocentric frame), for ``env.pairwise=vmas`` (up to ``--vmas-max``) and ``vectorised``: the policy's forward and
  the wrapped env step, and the decision cost per agent (both, divided by N);
- per agent-sample, one update of the HGAT-VB loss (online and target forwards, backward, Adam) on a minibatch of
  ``max(1, 1280 // N)`` transitions from a 4-step rollout (``pairwise=vectorised``; the update does not depend on it).

``python -m benchmarks.vmas_scaling [--sizes 5 20 100 1000] [--steps 3] [--vmas-max 100]
[--out benchmarks/results/vmas_scaling/vmas_scaling]`` writes OUT.json and OUT.md (the table) with the command,
and the machine block.
"""
from __future__ import annotations

import argparse
import cProfile
import json
import math
import pstats
import statistics
import sys
import time
from pathlib import Path

import torch

from benchmarks.common import at_end, command, machine, update_seconds, vmas_discovery_world, write_json
from torchrl_hgat.bookkeeping import seed_everything


def vmas_step(n: int, steps: int) -> dict:
    """VMAS's own median step (ms) and the ``collides`` calls of one step."""
    import vmas

    semi = math.sqrt(n / 5)
    env = vmas.make_env("discovery", num_envs=1, device="cpu", continuous_actions=False, seed=0, n_agents=n,
                        n_targets=round(7 * n / 5), x_semidim=semi, y_semidim=semi, targets_respawn=False)
    env.reset()
    gen, times = torch.Generator().manual_seed(0), []
    for i in range(steps + 1):
        actions = [torch.randint(0, 5, (1,), generator=gen) for _ in range(n)]
        start = time.process_time()
        env.step(actions)
        if i:
            times.append(time.process_time() - start)
    profile = cProfile.Profile()
    profile.enable()
    env.step([torch.randint(0, 5, (1,), generator=gen) for _ in range(n)])
    profile.disable()
    calls = sum(stat[1] for func, stat in pstats.Stats(profile).stats.items() if func[2] == "collides")
    return {"vmas_step_ms": 1e3 * statistics.median(times), "collides_calls_per_step": calls}


def build(n: int, pairwise: str):
    """``(algorithm, nets, env)``: an untrained HGAT-VB and discovery at ``n`` agents with ``pairwise``."""
    from torchrl_hgat.config import parse_overrides
    from torchrl_hgat.train import check_config

    seed_everything(0)
    cfg = parse_overrides([*vmas_discovery_world(n), f"env.pairwise={pairwise}", "algo=hgat_vb", "model.hidden=128",
                           "model.dtype=fp32", "model.frame=egocentric"])
    algorithm = check_config(cfg)
    nets = algorithm.build_networks(cfg.env.make(num_envs=1))
    return algorithm, nets, algorithm.make_env(nets, num_envs=1, seed=0)


def acting(n: int, pairwise: str, steps: int) -> dict:
    """Median policy forward and wrapped env step (ms), per-agent decision cost (µs), and what the env emits."""
    algorithm, nets, env = build(n, pairwise)
    policy = algorithm.policy(nets, 0.0)
    td, forward, step = env.reset(), [], []
    with torch.no_grad():
        for i in range(steps + 1):
            start = time.process_time()
            td = policy(td)
            middle = time.process_time()
            td = env.step_mdp(env.step(td))
            if i:
                forward.append(middle - start)
                step.append(time.process_time() - middle)
    masks = any("mask" in str(k) for k in td.keys(True, True))
    f, s = statistics.median(forward), statistics.median(step)
    return {"policy_forward_ms": 1e3 * f, "env_step_ms": 1e3 * s, "decision_us_per_agent": 1e6 * (f + s) / n,
            "masks": "dense" if masks else "none (neighbour lists rebuilt from the states)", "pairwise": env.pairwise}


def update(n: int, updates: int = 6) -> dict:
    """Median per-agent-sample time (µs) of one HGAT-VB update on ``max(1, 1280 // n)`` transitions."""
    algorithm, nets, env = build(n, "vectorised")
    with torch.no_grad():
        data = env.rollout(4, algorithm.policy(nets, 0.3), break_when_any_done=False).reshape(-1)
    batch = max(1, 1280 // n)
    times = update_seconds(algorithm, algorithm.make_loss("agent", nets["agent"]), data, "agent", batch, updates,
                           warmup=1)
    return {"minibatch": batch, "update_us_per_agent_sample": 1e6 * statistics.median(times) / (batch * n)}


def markdown(result: dict) -> str:
    """The table of ``result``'s rows."""
    lines = [f"`{result['command']}`; {result['machine']['cpu']}, {result['machine']['cores']} cores, load "
             f"{result['machine']['load_average'][0]:.1f} / {result['machine']['load_average_end'][0]:.1f}"
             " at start / end; one thread, CPU ms of this process.", "",
             "| N agents | targets | VMAS step | VMAS `collides` calls | env.pairwise | HGAT-VB forward | wrapped env step "
             "| decision µs / agent | update µs / agent-sample | masks |", "|---|---|---|---|---|---|---|---|---|---|"]
    for row in result["rows"]:
        own = (f"{row['vmas_step_ms']:,.0f} ms | {row['collides_calls_per_step']:,}" if "vmas_step_ms" in row
               else "not run | not run")
        for a in row["acting"]:
            lines.append(f"| {row['n_agents']:,} | {row['n_targets']:,} | {own} | {a['pairwise']} | "
                         f"{a['policy_forward_ms']:.1f} ms | {a['env_step_ms']:,.1f} ms | {a['decision_us_per_agent']:,.0f} | "
                         f"{row['update_us_per_agent_sample']:,.0f} | {a['masks'].split(' ')[0]} |")
    return "\n".join(lines) + "\n"


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--sizes", type=int, nargs="+", default=[5, 20, 100, 1000])
    p.add_argument("--steps", type=int, default=3, help="timed steps per size (after one warm-up)")
    p.add_argument("--vmas-max", type=int, default=100, help="largest N stepped with VMAS's own pairwise passes")
    p.add_argument("--out", default="benchmarks/results/vmas_scaling/vmas_scaling")
    args = p.parse_args(argv)
    torch.set_num_threads(1)
    block = machine(("vmas",))
    rows = []
    for n in args.sizes:
        row = {"n_agents": n, "n_targets": round(7 * n / 5)}
        modes = ("vmas", "vectorised") if n <= args.vmas_max else ("vectorised",)
        if n <= args.vmas_max:
            row.update(vmas_step(n, args.steps))
        row["acting"] = [acting(n, mode, args.steps) for mode in modes]
        row.update(update(n))
        rows.append(row)
        print(json.dumps(row), flush=True)
    result = {"command": command("vmas_scaling", sys.argv[1:] if argv is None else argv), "machine": at_end(block),
              "threads": 1, "clock": "process_time", "rows": rows}
    out = Path(args.out)
    write_json(out.with_suffix(".json"), result)
    out.with_suffix(".md").write_text(markdown(result))
    print(markdown(result))
    print(f"wrote {out.with_suffix('.json')} and .md")
    return 0


if __name__ == "__main__":
    sys.exit(main())
