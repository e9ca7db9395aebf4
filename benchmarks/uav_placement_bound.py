"""An omniscient reference for UAV recon: fly to a greedy static placement and hold it, at epsilon 0 and 0.3.

    python -m benchmarks.uav_placement_bound --episodes 200 \
        --out benchmarks/results/uav_placement_bound/uav_placement_bound
    python -m benchmarks.uav_placement_bound env.poi_distribution=clustered env.max_speed=4 env.acc=2   # any env.*
    python -m benchmarks.uav_placement_bound --grid --episodes 64 \
        --out benchmarks/results/uav_placement_bound/uav_placement_bound_grid

Per world, at the first step of the episode, the controller reads every PoI (not only the observed ones),
places N discs of the recon range greedily on PoI positions and a 2.5-unit grid (each disc where it covers
the most PoIs not yet covered), gives each disc to a UAV (closest free pair first), and flies each UAV to its
disc centre and holds it there (desired velocity ``gain·(target − x)``, the discrete action closest to it). With
``epsilon`` each action is replaced by a uniform one with that probability, the test protocol of the learned
policies. It shows what hovering over the best spots gives under that protocol: coverage is bounded by the
placement's own coverage (``placement_coverage``), and fairness by the share of PoIs it covers.
``--grid`` runs the table over PoI layout (uniform, clustered) x (max speed, acc) in {(10, 5), (10, 2.5),
(4, 4), (4, 2)} x epsilon, the settings that tell the literal Table 1 rules (uniform, 10, 5) from the
authors' earlier public setting (clustered, 4, 2: ``env=uav_recon_drgn``). Writes ``OUT.json`` (means,
stds, command, the machine block) and, with ``--grid``, ``OUT.md`` (the table).
"""
from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import torch
from tensordict import TensorDictBase
from tensordict.nn import TensorDictModuleBase, TensorDictSequential

from benchmarks.common import command, machine, write_json
from torchrl_hgat.config import parse_overrides
from torchrl_hgat.evaluation import evaluate
from torchrl_hgat.heuristics import choose_action
from torchrl_hgat.modules import random_actions

GRID = [(layout, speed, acc) for layout in ("uniform", "clustered") for speed, acc in ((10, 5), (10, 2.5), (4, 4), (4, 2))]


def greedy_placement(poi: torch.Tensor, n_discs: int, radius: float, area_size: float,
                     spacing: float = 2.5) -> tuple[torch.Tensor, torch.Tensor]:
    """Disc centres ``[B, n_discs, 2]`` chosen greedily among the PoIs ``[B, n, 2]`` and a grid of the given
    spacing, each where it covers the most PoIs not yet covered, and the share of PoIs they cover ``[B]``."""
    axis = torch.arange(spacing / 2, area_size, spacing, device=poi.device)
    grid = torch.cartesian_prod(axis, axis).expand(poi.shape[0], -1, -1)
    candidates = torch.cat([poi, grid], 1)  # [B, c, 2]
    cover = torch.cdist(candidates, poi) < radius  # [B, c, n]
    covered = torch.zeros(poi.shape[:2], dtype=torch.bool, device=poi.device)
    rows = torch.arange(poi.shape[0], device=poi.device)
    centres = []
    for _ in range(n_discs):  # greedy rounds, once per episode
        gain = (cover & ~covered.unsqueeze(1)).sum(-1)  # [B, c]
        best = gain.argmax(-1)  # [B]
        centres.append(candidates[rows, best])
        covered |= cover[rows, best]
    return torch.stack(centres, 1), covered.float().mean(-1)


def assign(pos: torch.Tensor, targets: torch.Tensor) -> torch.Tensor:
    """Each UAV's target ``[B, N, 2]``: repeatedly the closest free (UAV, target) pair."""
    B, N, _ = pos.shape
    dist = torch.cdist(pos, targets)  # [B, uav, target]
    out = torch.empty_like(pos)
    rows = torch.arange(B)
    for _ in range(N):
        flat = dist.reshape(B, -1).argmin(-1)
        uav, target = flat // N, flat % N
        out[rows, uav] = targets[rows, target]
        dist[rows, uav, :] = float("inf")
        dist[rows, :, target] = float("inf")
    return out


class PlacementPolicy(TensorDictModuleBase):
    """Reads ``(uav, "state")`` ``[B, N, 4]`` and ``(poi, "state")`` ``[B, n, 2]``, writes ``(uav, "action")``."""

    def __init__(self, recon_range: float, area_size: float, max_speed: float, acc: float, gain: float = 1.0) -> None:
        super().__init__()
        self.in_keys = [("uav", "state"), ("poi", "state")]
        self.out_keys = [("uav", "action")]
        self.recon_range, self.area_size, self.gain = recon_range, area_size, gain
        self.max_speed, self.acc = max_speed, acc
        self._poi = self._targets = None
        self.placement_coverage: list[float] = []

    def forward(self, tensordict: TensorDictBase) -> TensorDictBase:
        state = tensordict.get(("uav", "state"))
        pos, vel = state[..., :2], state[..., 2:4]
        poi = tensordict.get(("poi", "state"))[..., :2]
        if self._poi is None or self._poi.shape != poi.shape or not torch.equal(self._poi, poi):  # a new episode
            centres, share = greedy_placement(poi, pos.shape[1], self.recon_range, self.area_size)
            self._poi, self._targets = poi.clone(), assign(pos, centres)
            self.placement_coverage.extend(share.tolist())
        desired = self.gain * (self._targets - pos)
        norm = desired.norm(dim=-1, keepdim=True).clamp_min(1e-9)
        desired = desired * torch.clamp(self.max_speed / norm, max=1.0)
        tensordict.set(("uav", "action"), choose_action(vel, desired, self.acc, self.max_speed))
        return tensordict


def bound(overrides: list[str], eps: float, episodes: int, seed: int) -> dict:
    """The placement controller's episode metrics under ``overrides`` (``env.*``) at ``eps``."""
    cfg = parse_overrides(overrides)
    placement = PlacementPolicy(cfg.env.recon_range, cfg.env.area_size, cfg.env.max_speed, cfg.env.acc)
    policy = TensorDictSequential(placement, random_actions("uav", 5, eps)) if eps else placement
    metrics = evaluate(lambda b, s: cfg.env.make(num_envs=b, seed=seed + s), lambda env: policy, episodes, seed=seed)
    share = torch.tensor(placement.placement_coverage)
    metrics["placement_coverage"] = {"mean": share.mean().item(), "std": share.std().item()}
    return metrics


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--sizes", type=int, nargs="+", default=[20])
    parser.add_argument("--epsilons", type=float, nargs="+", default=[0.0, 0.3])
    parser.add_argument("--episodes", type=int, default=200)
    parser.add_argument("--seed", type=int, default=1000)
    parser.add_argument("--threads", type=int, default=1)
    parser.add_argument("--grid", action="store_true", help="the table over layout x (max speed, acc) x epsilon")
    parser.add_argument("--out", default="benchmarks/results/uav_placement_bound/uav_placement_bound")
    parser.add_argument("overrides", nargs="*", help="env.* overrides, e.g. env.poi_distribution=clustered")
    args = parser.parse_args()
    torch.set_num_threads(args.threads)
    start = time.time()
    settings = [[*args.overrides, f"env.poi_distribution={layout}", f"env.max_speed={speed}", f"env.acc={acc}"]
                for layout, speed, acc in GRID] if args.grid else [args.overrides]
    results, rows = {}, []
    for n in args.sizes:
        for overrides in settings:
            for eps in args.epsilons:
                metrics = bound([*overrides, f"env.n_uavs={n}"], eps, args.episodes, args.seed)
                name = " ".join([f"N={n}", *overrides, f"eps={eps:g}"])
                results[name] = metrics
                rows.append((n, " ".join(o.split("=", 1)[1] for o in overrides[-3:]) if args.grid else "", eps, metrics))
                print(f"{name}: " + "  ".join(f"{k} {v['mean']:.3f} ± {v['std']:.3f}" for k, v in metrics.items()))
    out = Path(args.out)
    write_json(out.with_suffix(".json"), {
        "command": command("uav_placement_bound", sys.argv[1:]), "episodes": args.episodes,
        "seconds": time.time() - start, "machine": machine(), "results": results})
    if args.grid:
        lines = ["| N | PoIs, max speed, acc | eps | coverage | fairness | energy | placement covers |", "|---" * 7 + "|"]
        lines += [f"| {n} | {setting} | {eps:g} | " + " | ".join(f"{m[k]['mean']:.3f}" for k in
                  ("coverage", "fairness", "energy", "placement_coverage")) + " |" for n, setting, eps, m in rows]
        out.with_suffix(".md").write_text("\n".join(lines) + "\n")
        print("\n".join(lines))
    print(f"wrote {out.with_suffix('.json')}")


if __name__ == "__main__":
    main()
