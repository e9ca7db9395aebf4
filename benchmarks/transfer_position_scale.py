"""Why the N = 20 policy covers less in larger worlds: the position normalisation, probed.

The network maps positions to about [-1, 1] with the env's own ``state_scale()`` (centre and half side of the
area), so in a larger world at constant density the same local geometry reads smaller. This evaluates the
N = 20 checkpoint at ``--n-uavs`` UAVs (area 200·sqrt(N/20), 6N PoIs, ε = 0.3, seeded) twice: with the env's
normalisation (what ``evaluate`` does) and with the N = 20 world's (centre 100, half side 100).

``python benchmarks/transfer_position_scale.py [--n-uavs 100] [--episodes 10]
[--out benchmarks/results/transfer_position_scale/transfer_position_scale.json]``
"""
from __future__ import annotations

import argparse
import json
import math
import sys
from pathlib import Path

import torch

from torchrl_hgat.algorithms import get_algorithm
from torchrl_hgat.bookkeeping import versions
from torchrl_hgat.checkpoint import checkpoint_config, load_checkpoint, load_networks
from torchrl_hgat.config import parse_overrides
from torchrl_hgat.evaluation import evaluate


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--checkpoint", default="benchmarks/results/headline/hgat_vb_uav_n20.pt")
    p.add_argument("--n-uavs", type=int, default=100)
    p.add_argument("--episodes", type=int, default=10)
    p.add_argument("--out", default="benchmarks/results/transfer_position_scale/transfer_position_scale.json")
    args = p.parse_args()
    torch.set_num_threads(1)
    state = load_checkpoint(args.checkpoint)
    n = args.n_uavs
    cfg = parse_overrides([f"env.n_uavs={n}", f"env.n_pois={6 * n}", f"env.area_size={200 * math.sqrt(n / 20)}"],
                          base=checkpoint_config(state))
    algorithm = get_algorithm(cfg)
    rows = {}
    for scale in ("this world's", "the N = 20 world's"):
        nets = load_networks(state, cfg.env.make(num_envs=1))
        if scale != "this world's":
            net = nets["uav"]
            for g in net.scaled_groups:
                getattr(net, f"state_loc_{g}")[:2] = 100.0
                getattr(net, f"state_scale_{g}")[:2] = 100.0
        result = evaluate(lambda k, c: algorithm.make_env(nets, num_envs=k, seed=1000 + c),  # noqa: B023
                          lambda env: algorithm.policy(nets, 0.3), episodes=args.episodes, chunk=args.episodes,
                          seed=1000)
        rows[scale] = result
        print(f"N={n} positions normalised by {scale} area: coverage {result['coverage']['mean']:.3f} "
              f"± {result['coverage']['std']:.3f}")
    out = Path(args.out)
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(json.dumps({"command": "python " + " ".join(sys.argv), "versions": versions(), "n_uavs": n,
                               "epsilon": 0.3, "checkpoint": args.checkpoint, "results": rows}, indent=2))
    print(f"wrote {out}")


if __name__ == "__main__":
    main()
