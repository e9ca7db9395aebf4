"""Soak test of both environments: many random world-steps at odd sizes, counting every broken invariant.

    python -m benchmarks.soak --threads 1

Steps ``UAVReconEnv`` and ``PredatorPreyEnv`` for ``--world-steps`` (10^6) world-steps each, split evenly over
the configurations below (num_envs 37 and 129, odd agent and PoI counts, areas, ranges, speeds and episode
lengths), with uniform random actions and TorchRL's auto-reset (``step_and_maybe_reset``). Every emitted
observation is checked: each step's ``"next"`` and the fresh worlds of every reset. Counted, all of which
must be 0:

* ``nonfinite[key]``: NaN/inf elements of every float entry (states, rewards, metrics);
* ``outside_area[group]``: entities with a coordinate outside ``[0, area_size]``;
* ``over_speed[group]``: agents with ``|v| > max_speed·(1 + 1e-5)`` (the relative tolerance covers the float32
  rounding of the rescaling ``v·max_speed/|v|``, about 1e-7);
* ``metric_outside_01[m]``: metric values outside ``[-1e-6, 1 + 1e-6]`` (float32 rounding of Jain's index at 1);
* ``asymmetric[mask]``: entries where a mask the rules make symmetric differs from its transpose
  (``comm_mask`` within a group, ``obs_mask[uav][uav]``, and ``obs_mask[predator][prey]`` against
  ``obs_mask[prey][predator]``);
* ``missing_self_loop[mask]``: alive agents whose diagonal entry is False in ``obs_mask[a][a]`` / ``comm_mask[a][a]``;
* ``dead_prey_in_mask``: True entries in a dead prey's row or column of any mask;
* ``rule_mismatch[mask]``: entries that differ from the distance rule recomputed in float64 from the emitted
  states (pairs within a relative 1e-5 of the range are left out and counted in ``(info) near_boundary_pairs``);
* UAV recon only: ``poi_moved`` (a PoI whose position changed during a step);
* predator–prey only: ``dead_prey_moving`` (a prey dead before the step whose position changed or whose
  velocity is not 0), ``elimination_mismatch`` (a prey alive after the step with a predator in attack range, or
  newly dead with none) and ``terminated_mismatch`` (``terminated`` differs from "no prey alive");
  ``(info) prey_eliminated`` counts the eliminations.

Vectorised over worlds and agents (a Python loop over steps only). Writes ``--out`` (``results/soak/soak.json``) with
the command, the machine block, wall-clock and the counts, and prints a table.
"""
from __future__ import annotations

import argparse
import math
import sys
import time
from collections import Counter
from pathlib import Path

import torch

from benchmarks.common import RESULTS, at_end, command, machine, write_json
from torchrl_hgat.envs import N_ACTIONS, PredatorPreyEnv, UAVReconEnv, squared_distance

SPEED_RTOL = 1e-5
METRIC_TOL = 1e-6
BOUNDARY_RTOL = 1e-5

#: UAVReconEnv keyword arguments (episode lengths from 3 to 101, areas from 13 to 211).
UAV_CONFIGS = (
    dict(num_envs=37, n_uavs=1, n_pois=1, area_size=13.0, recon_range=3.0, obs_range=5.5, comm_range=7.0,
         max_speed=2.5, acc=1.25, episode_length=7),
    dict(num_envs=129, n_uavs=7, n_pois=23, area_size=97.0, recon_range=10.0, obs_range=15.0, comm_range=30.0,
         episode_length=33, poi_distribution="clustered"),
    dict(num_envs=37, n_uavs=23, n_pois=61, area_size=211.0, recon_range=9.5, obs_range=17.0, comm_range=29.0,
         max_speed=7.0, acc=13.0, episode_length=101, hover_energy=0.25, move_energy=0.75),
    dict(num_envs=129, n_uavs=61, n_pois=43, area_size=199.0, episode_length=3, poi_distribution="clustered"),
    dict(num_envs=37, n_uavs=61, n_pois=3, area_size=31.0, recon_range=4.0, obs_range=0.5, comm_range=1000.0,
         max_speed=3.0, acc=1.5, episode_length=19),
    dict(num_envs=129, n_uavs=1, n_pois=121, area_size=47.0, recon_range=12.0, obs_range=3.0, comm_range=1.0,
         max_speed=11.0, acc=5.5, episode_length=57),
)
#: PredatorPreyEnv keyword arguments (1..9 predators and prey).
PP_CONFIGS = (
    dict(num_envs=37, n_predators=1, n_prey=1, area_size=11.0, attack_range=1.5, obs_range=4.0, comm_range=6.0,
         predator_max_speed=2.0, prey_max_speed=3.0, episode_length=9),
    dict(num_envs=129, n_predators=3, n_prey=7, area_size=53.0, attack_range=5.0, obs_range=17.0, comm_range=41.0,
         predator_max_speed=6.0, prey_max_speed=7.5, episode_length=37),
    dict(num_envs=37, n_predators=9, n_prey=9, episode_length=100),
    dict(num_envs=129, n_predators=5, n_prey=1, area_size=71.0, attack_range=12.5, obs_range=23.0, comm_range=9.0,
         predator_max_speed=11.0, prey_max_speed=9.0, episode_length=61),
    dict(num_envs=37, n_predators=7, n_prey=3, area_size=149.0, attack_range=3.0, obs_range=61.0, comm_range=0.7,
         predator_max_speed=13.0, prey_max_speed=17.0, episode_length=131),
    dict(num_envs=129, n_predators=2, n_prey=8, area_size=29.0, attack_range=0.9, obs_range=200.0, comm_range=29.0,
         predator_max_speed=3.0, prey_max_speed=4.0, episode_length=1),
)


def distances(pos_a: torch.Tensor, pos_b: torch.Tensor) -> torch.Tensor:
    """``[B, n, m]`` float64 squared distances of the emitted float32 positions ``[B, n, 2]``, ``[B, m, 2]``."""
    return squared_distance(pos_a.double(), pos_b.double())


def rule(d: torch.Tensor, radius: float) -> tuple[torch.Tensor, torch.Tensor]:
    """``(d < radius², decidable)``, both bool like the squared distances ``d``; ``decidable`` is False within
    a relative ``BOUNDARY_RTOL`` of the range."""
    r2 = float(radius) ** 2
    return d < r2, (d - r2).abs() > BOUNDARY_RTOL * r2


class Tally:
    """Named counts, summed over steps as 0-d tensors (no sync per step)."""

    def __init__(self) -> None:
        self.counts: dict[str, torch.Tensor] = {}

    def add(self, name: str, value: torch.Tensor) -> None:
        value = value.count_nonzero()
        self.counts[name] = self.counts[name] + value if name in self.counts else value

    def mismatch(self, name: str, mask: torch.Tensor, expected: torch.Tensor, decidable: torch.Tensor) -> None:
        self.add(f"rule_mismatch[{name}]", (mask != expected) & decidable)
        self.add("(info) near_boundary_pairs", ~decidable)

    def common(self, td, groups: dict[str, float], area_size: float) -> None:
        """Finite floats, positions in the area and speeds under ``groups[g]`` (max speed of agent group g)."""
        for key, value in td.items(True, True):
            if value.is_floating_point():
                self.add(f"nonfinite[{'/'.join(key if isinstance(key, tuple) else (key,))}]", ~torch.isfinite(value))
        for group in td.keys():
            if group in groups or group == "poi":
                pos = td[group, "state"][..., :2]
                self.add(f"outside_area[{group}]", ((pos < 0) | (pos > area_size)).any(-1))
        for group, vmax in groups.items():
            speed = td[group, "state"][..., 2:4].norm(dim=-1)
            self.add(f"over_speed[{group}]", speed > vmax * (1 + SPEED_RTOL))
        for name, value in td["metrics"].items():
            self.add(f"metric_outside_01[{name}]", ~((value >= -METRIC_TOL) & (value <= 1 + METRIC_TOL)))

    def result(self) -> dict[str, int]:
        return {name: int(value) for name, value in sorted(self.counts.items())}


def diagonal(mask: torch.Tensor) -> torch.Tensor:
    return mask.diagonal(dim1=-2, dim2=-1)


def check_uav(tally: Tally, env: UAVReconEnv, td, before=None) -> None:
    """Count broken invariants of one UAV-recon observation ``td`` (batch ``[b]``); with ``before``, the
    observation the step started from, also PoIs that moved."""
    tally.common(td, {"uav": env.max_speed}, env.area_size)
    pos, poi = td["uav", "state"][..., :2], td["poi", "state"]
    if before is not None:
        tally.add("poi_moved", (poi != before["poi", "state"]).any(-1))
    obs_uu, obs_up, comm = td["uav", "obs_mask", "uav"], td["uav", "obs_mask", "poi"], td["uav", "comm_mask", "uav"]
    tally.add("asymmetric[uav obs_mask uav]", obs_uu != obs_uu.mT)
    tally.add("asymmetric[uav comm_mask uav]", comm != comm.mT)
    tally.add("missing_self_loop[uav obs_mask uav]", ~diagonal(obs_uu))
    tally.add("missing_self_loop[uav comm_mask uav]", ~diagonal(comm))
    uu = distances(pos, pos)
    tally.mismatch("uav obs_mask uav", obs_uu, *rule(uu, env.obs_range))
    tally.mismatch("uav obs_mask poi", obs_up, *rule(distances(pos, poi), env.obs_range))
    tally.mismatch("uav comm_mask uav", comm, *rule(uu, env.comm_range))


def check_pp(tally: Tally, env: PredatorPreyEnv, td, before=None) -> None:
    """Count broken invariants of one predator–prey observation ``td`` (batch ``[b]``); with ``before``, the
    observation the step started from, also those of the step (frozen dead prey, eliminations, termination)."""
    tally.common(td, {"predator": env.predator_max_speed, "prey": env.prey_max_speed}, env.area_size)
    pred, prey, alive = td["predator", "state"], td["prey", "state"], td["prey", "alive"]
    dead = ~alive
    m = {(a, kind, g): td[a, kind, g] for a, kind, g in (
        ("predator", "obs_mask", "predator"), ("predator", "obs_mask", "prey"), ("predator", "comm_mask", "predator"),
        ("prey", "obs_mask", "predator"), ("prey", "obs_mask", "prey"), ("prey", "comm_mask", "prey"))}
    name = {key: " ".join(key) for key in m}
    for a, g in (("predator", "predator"), ("prey", "prey")):
        comm = m[a, "comm_mask", g]
        tally.add(f"asymmetric[{a} comm_mask {g}]", comm != comm.mT)
    tally.add("asymmetric[predator obs_mask prey vs prey obs_mask predator]",
              m["predator", "obs_mask", "prey"] != m["prey", "obs_mask", "predator"].mT)
    for a, kind in (("predator", "obs_mask"), ("predator", "comm_mask")):
        tally.add(f"missing_self_loop[{a} {kind} {a}]", ~diagonal(m[a, kind, a]))
    for kind in ("obs_mask", "comm_mask"):
        tally.add(f"missing_self_loop[prey {kind} prey]", ~diagonal(m["prey", kind, "prey"]) & alive)
    for key, mask in m.items():
        if key[0] == "prey":
            tally.add("dead_prey_in_mask", mask & dead.unsqueeze(-1))
        if key[2] == "prey":
            tally.add("dead_prey_in_mask", mask & dead.unsqueeze(-2))
    pq = distances(pred[..., :2], prey[..., :2])
    pp_obs, pp_ok = rule(pq, env.obs_range)
    eye = torch.eye(env.n_predators, dtype=torch.bool).expand_as(m["predator", "obs_mask", "predator"])
    tally.mismatch(name["predator", "obs_mask", "predator"], m["predator", "obs_mask", "predator"], eye,
                   torch.ones_like(eye))
    tally.mismatch(name["predator", "obs_mask", "prey"], m["predator", "obs_mask", "prey"],
                   pp_obs & alive.unsqueeze(-2), pp_ok)
    tally.mismatch(name["predator", "comm_mask", "predator"], m["predator", "comm_mask", "predator"],
                   *rule(distances(pred[..., :2], pred[..., :2]), env.comm_range))
    tally.mismatch(name["prey", "obs_mask", "predator"], m["prey", "obs_mask", "predator"],
                   pp_obs.mT & alive.unsqueeze(-1), pp_ok.mT)
    diag = torch.diag_embed(alive)
    tally.mismatch(name["prey", "obs_mask", "prey"], m["prey", "obs_mask", "prey"], diag, torch.ones_like(diag))
    qq, qq_ok = rule(distances(prey[..., :2], prey[..., :2]), env.comm_range)
    tally.mismatch(name["prey", "comm_mask", "prey"], m["prey", "comm_mask", "prey"],
                   qq & alive.unsqueeze(-1) & alive.unsqueeze(-2), qq_ok)
    if before is None:
        return
    was_alive = before["prey", "alive"]
    moved = (prey[..., :2] != before["prey", "state"][..., :2]).any(-1) | (prey[..., 2:] != 0).any(-1)
    tally.add("dead_prey_moving", ~was_alive & moved)
    attack, attack_ok = rule(pq, env.attack_range)
    threatened, sure = attack.any(-2), (attack & attack_ok).any(-2) | (~attack & attack_ok).all(-2)
    tally.add("(info) prey_eliminated", was_alive & dead)
    tally.add("elimination_mismatch", sure & ((alive & threatened) | (was_alive & dead & ~threatened)))
    tally.add("terminated_mismatch", td["terminated"].squeeze(-1) != ~alive.any(-1))


def soak(make, check, configs, world_steps: int, seed: int) -> dict:
    """Step every configuration for its share of ``world_steps``; counts, steps and episode ends."""
    tally, rows, totals = Tally(), [], Counter()
    share = math.ceil(world_steps / len(configs))
    for i, kwargs in enumerate(configs):
        env = make(**kwargs, seed=seed + i)
        gen = torch.Generator().manual_seed(seed + i)
        td = env.reset()
        check(tally, env, td)
        steps = math.ceil(share / env.num_envs)
        start = time.perf_counter()
        for _ in range(steps):
            for key in env.action_keys:
                td[key] = torch.randint(0, N_ACTIONS, env.full_action_spec[key].shape, generator=gen)
            out, root = env.step_and_maybe_reset(td)
            nxt = out["next"]
            check(tally, env, nxt, td)
            done = nxt["done"].squeeze(-1)
            if bool(done.any()):
                check(tally, env, root[done])
            totals["episodes_ended"] += int(done.sum())
            totals["terminated"] += int(nxt["terminated"].sum())
            td = root
        totals["world_steps"] += steps * env.num_envs
        rows.append({"config": kwargs, "steps": steps, "world_steps": steps * env.num_envs,
                     "seconds": time.perf_counter() - start})
    return {"counts": tally.result(), "totals": dict(totals), "configs": rows}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--world-steps", type=int, default=10 ** 6, help="world-steps per environment")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--threads", type=int, default=None, help="torch intra-op threads (default: torch's)")
    parser.add_argument("--out", type=Path, default=RESULTS / "soak" / "soak.json")
    args = parser.parse_args()
    if args.threads is not None:
        torch.set_num_threads(args.threads)
    start, block = time.perf_counter(), machine()
    results = {"UAVReconEnv": soak(UAVReconEnv, check_uav, UAV_CONFIGS, args.world_steps, args.seed),
               "PredatorPreyEnv": soak(PredatorPreyEnv, check_pp, PP_CONFIGS, args.world_steps, args.seed)}
    report = {
        "command": command("soak", sys.argv[1:]), "machine": at_end(block), "wall_seconds": time.perf_counter() - start,
        "tolerances": {"speed_rtol": SPEED_RTOL, "metric_tol": METRIC_TOL, "boundary_rtol": BOUNDARY_RTOL},
        "all_zero": all(v == 0 for r in results.values() for k, v in r["counts"].items() if not k.startswith("(info)")),
        "results": results,
    }
    write_json(args.out, report)
    for env_name, r in results.items():
        print(f"\n{env_name}: " + ", ".join(f"{k} {v:,}" for k, v in r["totals"].items()))
        for name, value in r["counts"].items():
            print(f"  {name:62s} {value:>12,}")
    print(f"\nall counts 0 ((info) rows aside): {report['all_zero']}; {report['wall_seconds']:.0f} s; "
          f"wrote {args.out}")


if __name__ == "__main__":
    main()
