"""Environment throughput: env-steps/s and agent-steps/s with random actions.

Measured in one run, at num_envs ∈ {1, 64, 1024, 4096}:
  * ``UAVReconEnv`` (N=20, n=120) and ``PredatorPreyEnv`` (5 v 5), stepped as a collector does
    (``rand_action`` + ``step_and_maybe_reset``);
  * ``raw``: the same UAV-recon rules as a bare torch step on plain tensors (no TensorDicts, no
    specs) — kinematics, border clamp + penalty, coverage, all masks, rewards (eq. 7), running
    metrics, auto-reset — checked against the env on a shared episode before timing;
  * VMAS ``discovery`` (5 agents) and ``simple_tag`` (3 adversaries + 1 agent) with their default
    settings through TorchRL's ``VmasEnv`` (``pip install vmas``), the same stepping loop.

Each figure is the best of ``--reps`` timed runs (per wall second, or with ``--clock cpu`` per
CPU second of this process) of at least ``--min-time`` seconds; the entries
of one num_envs are timed in turn in every round, so that they meet the same machine load (the
machine may be shared; the load average is recorded). Writes ``results/env_throughput/env_throughput.json``
and ``results/env_throughput/env_throughput.png`` (``--name`` changes the stem, ``--out`` the folder).
Run: ``python -m benchmarks.env_throughput``.
"""
from __future__ import annotations

import argparse
import json
import os
import sys
import time
from pathlib import Path

import torch

from benchmarks.common import RESULTS, at_end, command, interleaved, machine, write_json
from torchrl_hgat.envs import ACTION_DIRECTIONS, N_ACTIONS, PredatorPreyEnv, UAVReconEnv, squared_distance

SIZES = (1, 64, 1024, 4096)


class RawUAVRecon:
    """B UAV-recon worlds (docs/contract.md §5) on plain tensors; ``step(action [B, N])`` returns reward ``[B, N]``.

    After a step: ``pos``/``vel`` ``[B, N, 2]``, ``poi`` ``[B, n, 2]``, masks ``obs_uav``/``comm``
    ``[B, N, N]`` and ``obs_poi`` ``[B, N, n]``, metrics ``coverage``/``fairness``/``energy`` ``[B]``,
    ``done`` ``[B]``. Worlds done at the previous step are redrawn at the start of the next one.
    """

    def __init__(self, num_envs: int, n_uavs: int = 20, n_pois: int = 120, area_size: float = 200.0,
                 recon_range: float = 10.0, obs_range: float = 15.0, comm_range: float = 30.0,
                 max_speed: float = 10.0, acc: float = 5.0, hover_energy: float = 0.5,
                 move_energy: float = 0.5, penalty: float = 1.0, eta1: float = 1.0, eta2: float = 0.1,
                 episode_length: int = 100, seed: int = 0):
        self.B, self.N, self.n, self.L = num_envs, n_uavs, n_pois, area_size
        self.R2, self.obs2, self.comm2 = recon_range ** 2, obs_range ** 2, comm_range ** 2
        self.vmax, self.Eh, self.Em, self.p = max_speed, hover_energy, move_energy, penalty
        self.eta1, self.eta2, self.T = eta1, eta2, episode_length
        self.gen = torch.Generator().manual_seed(seed)
        self.acc_table = torch.tensor(ACTION_DIRECTIONS) * acc
        self.pos = torch.zeros(num_envs, n_uavs, 2)
        self.vel = torch.zeros(num_envs, n_uavs, 2)
        self.poi = torch.zeros(num_envs, n_pois, 2)
        self.t = torch.zeros(num_envs, dtype=torch.long)
        self.c = torch.zeros(num_envs, n_pois)
        self.energy_sum = torch.zeros(num_envs)
        self.reset(torch.ones(num_envs, dtype=torch.bool))

    def reset(self, mask: torch.Tensor, pos=None, vel=None, poi=None) -> None:
        """Redraw (or set from ``pos``/``vel``/``poi``) the worlds where ``mask`` ``[B]``; zero their metrics."""
        m = mask.view(-1, 1, 1)
        draw = (lambda k: torch.rand(self.B, k, 2, generator=self.gen) * self.L)
        self.pos = torch.where(m, draw(self.N) if pos is None else pos, self.pos)
        self.poi = torch.where(m, draw(self.n) if poi is None else poi, self.poi)
        self.vel = torch.where(m, 0.0 if vel is None else vel, self.vel)
        self.t = torch.where(mask, 0, self.t)
        self.c = torch.where(mask.view(-1, 1), 0.0, self.c)
        self.energy_sum = torch.where(mask, 0.0, self.energy_sum)
        self._masks(squared_distance(self.pos, self.poi), squared_distance(self.pos, self.pos))
        self.done = torch.zeros_like(mask)

    def _masks(self, d_up: torch.Tensor, d_uu: torch.Tensor) -> None:
        self.obs_poi = d_up < self.obs2
        self.obs_uav = d_uu < self.obs2
        self.comm = d_uu < self.comm2

    def step(self, action: torch.Tensor) -> torch.Tensor:
        if bool(self.done.any()):
            self.reset(self.done)
        vel = self.vel + self.acc_table[action]
        speed = vel.norm(dim=-1, keepdim=True)
        vel = torch.where(speed > self.vmax, vel * (self.vmax / speed.clamp_min(1e-12)), vel)
        pos = self.pos + vel
        out = (pos < 0) | (pos > self.L)
        self.pos = pos.clamp(0.0, self.L)
        self.vel = vel.masked_fill(out, 0.0)
        penalty = out.any(-1).float() * self.p                            # [B, N]

        d_up = squared_distance(self.pos, self.poi)                       # [B, N, n]
        cover = d_up < self.R2
        k = cover.sum(-2, keepdim=True)                                   # [B, 1, n]
        alone = (cover & (k == 1)).sum(-1).float()
        r_indv = torch.where(alone > 0, alone, -1.0)
        r_shared = (cover & (k >= 2)).float().div(k.clamp_min(1)).sum(-1)
        energy = self.Eh + self.vel.norm(dim=-1) / self.vmax * self.Em    # [B, N]
        reward = (self.eta1 * r_indv + self.eta2 * r_shared) / energy - penalty

        self.covered = k.squeeze(-2) > 0
        self.c += self.covered
        self.t += 1
        t = self.t.float()
        self.energy_sum += energy.mean(-1)
        total, sq = self.c.sum(-1), self.c.square().sum(-1)
        self.coverage = total / (self.n * t)
        self.fairness = torch.where(sq > 0, total.square() / (self.n * sq.clamp_min(1e-12)), 0.0)
        self.energy = self.energy_sum / t
        self._masks(d_up, squared_distance(self.pos, self.pos))
        self.done = self.t >= self.T
        return reward


def check_raw_matches_env(num_envs: int = 16, steps: int = 100) -> dict:
    """Run UAVReconEnv and RawUAVRecon from the same states with the same random actions for one
    episode; raise if any reward, mask, state, metric or done flag differs. Returns the max errors."""
    env = UAVReconEnv(num_envs=num_envs, seed=1)
    td = env.reset()
    raw = RawUAVRecon(num_envs)
    s = td["uav", "state"]
    raw.reset(torch.ones(num_envs, dtype=torch.bool), pos=s[..., :2], vel=s[..., 2:], poi=td["poi", "state"])
    gen = torch.Generator().manual_seed(2)
    err = {"reward": 0.0, "state": 0.0, "metrics": 0.0}
    for _ in range(steps):
        a = torch.randint(0, N_ACTIONS, (num_envs, env.n_uavs), generator=gen)
        td["uav", "action"] = a
        nxt = env.step(td)["next"]
        r = raw.step(a)
        err["reward"] = max(err["reward"], (nxt["uav", "reward"][..., 0] - r).abs().max().item())
        err["state"] = max(err["state"], (nxt["uav", "state"] - torch.cat([raw.pos, raw.vel], -1)).abs().max().item())
        for m in ("coverage", "fairness", "energy"):
            err["metrics"] = max(err["metrics"], (nxt["metrics", m][..., 0] - getattr(raw, m)).abs().max().item())
        masks = ((nxt["uav", "obs_mask", "poi"], raw.obs_poi), (nxt["uav", "obs_mask", "uav"], raw.obs_uav),
                 (nxt["uav", "comm_mask", "uav"], raw.comm), (nxt["done"][..., 0], raw.done))
        if not all(torch.equal(x, y) for x, y in masks):
            raise AssertionError("raw step and UAVReconEnv disagree on a mask or done flag")
        td = nxt
    if max(err.values()) > 1e-4:
        raise AssertionError(f"raw step and UAVReconEnv disagree: {err}")
    return err


def torchrl_stepper(env):
    """A closure doing one collector-style step of ``env`` with random actions."""
    state = {"td": env.reset()}

    def step():
        td = env.rand_action(state["td"])
        _, state["td"] = env.step_and_maybe_reset(td)
    return step


def raw_stepper(num_envs: int):
    raw = RawUAVRecon(num_envs)
    gen = torch.Generator().manual_seed(0)
    return lambda: raw.step(torch.randint(0, N_ACTIONS, (num_envs, raw.N), generator=gen))


def make(name: str, num_envs: int):
    """(step closure, agents per world) for a benchmark entry."""
    if name == "raw_uav":
        return raw_stepper(num_envs), 20
    if name == "uav_recon":
        env = UAVReconEnv(num_envs=num_envs, seed=0)
    elif name == "predator_prey":
        env = PredatorPreyEnv(num_envs=num_envs, seed=0)
    else:
        from torchrl.envs.libs.vmas import VmasEnv
        env = VmasEnv(name.removeprefix("vmas_"), num_envs=num_envs, device="cpu", seed=0)
    agents = sum(len(v) for v in env.group_map.values())
    return torchrl_stepper(env), agents


def plot(results: list[dict], path: Path, clock: str) -> None:
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, 2, figsize=(11, 4.2))
    styles = {"uav_recon": "o-", "raw_uav": "o--", "vmas_discovery": "s:", "predator_prey": "^-", "vmas_simple_tag": "v:"}
    for name, style in styles.items():
        rows = [r for r in results if r["env"] == name]
        if not rows:
            continue
        x = [r["num_envs"] for r in rows]
        for ax, key in zip(axes, ("env_steps_per_s", "agent_steps_per_s")):
            ax.plot(x, [r[key] for r in rows], style, label=name)
    for ax, title in zip(axes, ("env-steps/s", "agent-steps/s")):
        ax.set_xscale("log")
        ax.set_yscale("log")
        ax.set_xlabel("num_envs")
        ax.set_title(title)
        ax.grid(True, which="both", alpha=0.3)
    axes[0].axhline(30_000, color="grey", lw=0.8, ls="--")
    axes[0].text(1.2, 33_000, "target 30k (UAV, 1024)", fontsize=8, color="grey")
    axes[1].legend(fontsize=8)
    axes[0].set_ylabel("per wall second" if clock == "wall" else "per CPU second")
    fig.suptitle(f"random actions, CPU, {torch.get_num_threads()} torch thread(s), {clock} clock, best of runs",
                 fontsize=10)
    fig.tight_layout()
    fig.savefig(path, dpi=110)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--sizes", type=int, nargs="+", default=list(SIZES))
    parser.add_argument("--min-time", type=float, default=1.0, help="seconds per timed run")
    parser.add_argument("--reps", type=int, default=3, help="timed runs per entry (best kept)")
    parser.add_argument("--no-vmas", action="store_true", help="skip the VMAS baselines")
    parser.add_argument("--threads", type=int, default=None, help="torch intra-op threads (default: torch's)")
    parser.add_argument("--clock", choices=("wall", "cpu"), default="wall",
                        help="rates per wall second, or per CPU second of this process: with --threads 1 "
                             "the latter is what one free core gives, unaffected by other processes")
    parser.add_argument("--out", type=Path, default=RESULTS / "env_throughput")
    parser.add_argument("--name", default="env_throughput", help="stem of the .json/.png written")
    args = parser.parse_args()
    if args.threads is not None:
        torch.set_num_threads(args.threads)

    start = time.perf_counter()
    block = machine(() if args.no_vmas else ("vmas",))
    check = check_raw_matches_env()
    print(f"raw step matches UAVReconEnv over one episode (max abs errors {check})")
    names = ["uav_recon", "raw_uav", "predator_prey"] + ([] if args.no_vmas else ["vmas_discovery", "vmas_simple_tag"])
    results = []
    for num_envs in args.sizes:
        made = {name: make(name, num_envs) for name in names}
        runs = interleaved({name: m[0] for name, m in made.items()}, args.min_time, args.reps)
        for name in names:
            key = "steps_per_s" if args.clock == "wall" else "steps_per_cpu_s"
            rate = max(r[key] for r in runs[name])
            agents = made[name][1]
            row = {"env": name, "num_envs": num_envs, "agents_per_world": agents,
                   "env_steps_per_s": rate * num_envs, "agent_steps_per_s": rate * num_envs * agents,
                   "best_wall_env_steps_per_s": max(r["steps_per_s"] for r in runs[name]) * num_envs,
                   "best_cpu_env_steps_per_s": max(r["steps_per_cpu_s"] for r in runs[name]) * num_envs,
                   "load_1min": os.getloadavg()[0], "runs": runs[name]}
            results.append(row)
            print(f"{name:16s} num_envs={num_envs:5d}  {row['env_steps_per_s']:12,.0f} env-steps/s  "
                  f"{row['agent_steps_per_s']:14,.0f} agent-steps/s", flush=True)
        print(f"  (load average {os.getloadavg()[0]:.2f})", flush=True)
        del made

    by = {(r["env"], r["num_envs"]): r for r in results}
    ratios = {}
    for n in args.sizes:
        u = by[("uav_recon", n)]
        entry = {"raw_over_env": by[("raw_uav", n)]["env_steps_per_s"] / u["env_steps_per_s"]}
        if not args.no_vmas:
            entry["uav_over_discovery_agent_steps"] = u["agent_steps_per_s"] / by[("vmas_discovery", n)]["agent_steps_per_s"]
            entry["predator_prey_over_simple_tag_agent_steps"] = (
                by[("predator_prey", n)]["agent_steps_per_s"] / by[("vmas_simple_tag", n)]["agent_steps_per_s"])
        ratios[str(n)] = entry
    targets = {}
    if 1024 in args.sizes:
        r = ratios["1024"]
        targets = {"uav_1024_env_steps_per_s>=30000": by[("uav_recon", 1024)]["env_steps_per_s"] >= 30_000,
                   "uav_1024_raw_over_env<=1.5": r["raw_over_env"] <= 1.5}
        if not args.no_vmas:
            targets["uav_1024_over_discovery_agent_steps>=5"] = r["uav_over_discovery_agent_steps"] >= 5

    report = {
        "command": command("env_throughput", sys.argv[1:]), "machine": at_end(block), "clock": args.clock,
        "device": "cpu",
        "method": f"random actions; TorchRL envs: rand_action + step_and_maybe_reset; per num_envs, "
                  f"{args.reps} rounds timing every entry in turn for >= {args.min_time} s each (after 3 "
                  f"warm-up steps), best run kept",
        "raw_vs_env_max_abs_error": check,
        "results": results, "ratios": ratios, "targets": targets,
        "total_seconds": time.perf_counter() - start,
    }
    write_json(args.out / f"{args.name}.json", report)
    plot(results, args.out / f"{args.name}.png", args.clock)
    print(json.dumps({"ratios": ratios, "targets": targets}, indent=2))
    print(f"wrote {args.out / args.name}.json and .png in {report['total_seconds']:.0f} s")


if __name__ == "__main__":
    main()
