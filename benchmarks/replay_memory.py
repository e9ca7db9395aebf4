"""Replay memory per transition: entity states once + boolean masks (this project) vs padded observations.

    python -m benchmarks.replay_memory [--sizes 10 20 40 100 200] [--out benchmarks/results/replay_memory/replay_memory]

For UAV recon with n = 120 PoIs and N UAVs, measures the bytes of one stored world transition as the
trainer stores it (``TensorDictReplayBuffer`` + ``LazyTensorStorage``, read off the storage), split into
entity states + masks and GRU states, next to the layout of the DQN/DGN baselines (paper Sec. 6.1, 7):
every agent's observation as one float vector of all M = N + n entities' local states, zeros where
unobserved, for the state and the next state. Writes JSON and a PNG of bytes against N.
"""
from __future__ import annotations

import argparse
import sys
from pathlib import Path

import torch
from matplotlib.figure import Figure
from torchrl.data import LazyTensorStorage, TensorDictReplayBuffer

from benchmarks.common import command, machine, write_json
from torchrl_hgat.algorithms import get_algorithm
from torchrl_hgat.config import parse_overrides
from torchrl_hgat.plots import save_figure


def stored_bytes(n_uavs: int, hidden: int) -> dict:
    cfg = parse_overrides([f"env.n_uavs={n_uavs}", "env.num_envs=4", f"model.hidden={hidden}"])
    algo = get_algorithm(cfg)
    nets = algo.build_networks(cfg.env.make(num_envs=1))
    env = algo.make_env(nets, seed=0)
    with torch.no_grad():
        data = env.rollout(3, algo.collection_policy(nets, 0.3), break_when_any_done=False).reshape(-1)
    data = data.exclude(("uav", "action_value"), ("uav", "chosen_action_value"), ("uav", "episode_reward"),
                        ("next", "uav", "episode_reward"), "metrics", ("next", "metrics"))
    buffer = TensorDictReplayBuffer(storage=LazyTensorStorage(data.numel()))
    buffer.extend(data)
    stored = buffer.storage._storage  # the preallocated tensors, one row per transition
    per_key = {"/".join(k) if isinstance(k, tuple) else k: v.element_size() * v[0].numel()
               for k, v in stored.items(True, True)}
    hidden_bytes = sum(b for k, b in per_key.items() if k.endswith("hidden"))
    total = sum(per_key.values())
    n_pois = cfg.env.n_pois
    m = n_uavs + n_pois
    padded = 2 * n_uavs * (4 * n_uavs + 2 * n_pois) * 4  # obs and next obs, float32, per agent all M entities
    return {"n_uavs": n_uavs, "n_pois": n_pois, "entities_M": m, "hidden": hidden, "bytes_total": total,
            "bytes_states_masks_rest": total - hidden_bytes, "bytes_gru_states": hidden_bytes,
            "bytes_padded_observations": padded, "padded_over_states_masks": padded / (total - hidden_bytes),
            "per_key": per_key}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--sizes", type=int, nargs="+", default=[10, 20, 40, 100, 200])
    parser.add_argument("--hidden", type=int, default=128)
    parser.add_argument("--out", default="benchmarks/results/replay_memory/replay_memory")
    args = parser.parse_args()
    rows = [stored_bytes(n, args.hidden) for n in args.sizes]
    for r in rows:
        print(f"N={r['n_uavs']:4d}: states+masks {r['bytes_states_masks_rest'] / 1e3:8.1f} kB  "
              f"GRU states {r['bytes_gru_states'] / 1e3:8.1f} kB  padded observations "
              f"{r['bytes_padded_observations'] / 1e3:9.1f} kB  ({r['padded_over_states_masks']:.1f}x)")
    out = Path(args.out)
    write_json(out.with_suffix(".json"), {"command": command("replay_memory", sys.argv[1:]), "machine": machine(),
                                          "rows": rows})
    fig = Figure(figsize=(5.5, 3.6))
    ax = fig.subplots()
    ns = [r["n_uavs"] for r in rows]
    ax.plot(ns, [r["bytes_states_masks_rest"] / 1e3 for r in rows], "o-", label="entity states + bool masks")
    ax.plot(ns, [r["bytes_gru_states"] / 1e3 for r in rows], "s--", label=f"GRU states h, h' (H={args.hidden})")
    ax.plot(ns, [r["bytes_padded_observations"] / 1e3 for r in rows], "^-", label="padded per-agent observations")
    ax.set_xscale("log")
    ax.set_yscale("log")
    ax.set_xlabel("number of UAVs N (n = 120 PoIs)")
    ax.set_ylabel("kB per stored transition")
    ax.grid(alpha=0.3, which="both")
    ax.legend(fontsize=8)
    fig.tight_layout()
    save_figure(fig, out.with_suffix(".png"))
    print(f"wrote {out.with_suffix('.json')} and .png")


if __name__ == "__main__":
    main()
