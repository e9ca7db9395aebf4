"""Where UAVReconEnv's step time goes, against the raw-torch step of ``env_throughput.py``.

1. torch-profiler table of ``rand_action`` + ``step_and_maybe_reset`` at ``--num-envs``, ops grouped
   by input shape (so the ``[B, N, n]`` distance tensors stand out);
2. interleaved timing of the env and the raw step (both compute distances with
   ``envs.squared_distance``).

Run: ``python benchmarks/profile_uav_env.py --num-envs 1024 --threads 1``.
"""
from __future__ import annotations

import argparse
import os
import time

import torch
from torch.profiler import ProfilerActivity, profile

from env_throughput import RawUAVRecon
from torchrl_hgat.envs import N_ACTIONS, UAVReconEnv


def env_rate(num_envs: int, steps: int) -> float:
    """env-steps/s of UAVReconEnv with random actions over ``steps`` steps after 3 warm-up steps."""
    env = UAVReconEnv(num_envs=num_envs, seed=0)
    td = env.reset()
    for _ in range(3):
        td = env.rand_action(td)
        _, td = env.step_and_maybe_reset(td)
    t0 = time.perf_counter()
    for _ in range(steps):
        td = env.rand_action(td)
        _, td = env.step_and_maybe_reset(td)
    return num_envs * steps / (time.perf_counter() - t0)


def raw_rate(num_envs: int, steps: int) -> float:
    raw = RawUAVRecon(num_envs)
    for _ in range(3):
        raw.step(torch.randint(0, N_ACTIONS, (num_envs, raw.N)))
    t0 = time.perf_counter()
    for _ in range(steps):
        raw.step(torch.randint(0, N_ACTIONS, (num_envs, raw.N)))
    return num_envs * steps / (time.perf_counter() - t0)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--num-envs", type=int, default=1024)
    parser.add_argument("--steps", type=int, default=20)
    parser.add_argument("--rounds", type=int, default=3)
    parser.add_argument("--threads", type=int, default=None)
    args = parser.parse_args()
    if args.threads is not None:
        torch.set_num_threads(args.threads)
    B = args.num_envs
    print(f"num_envs={B} threads={torch.get_num_threads()} load={os.getloadavg()[0]:.2f}")

    env = UAVReconEnv(num_envs=B, seed=0)
    td = env.reset()
    for _ in range(3):
        td = env.rand_action(td)
        _, td = env.step_and_maybe_reset(td)
    with profile(activities=[ProfilerActivity.CPU], record_shapes=True) as prof:
        for _ in range(args.steps):
            td = env.rand_action(td)
            _, td = env.step_and_maybe_reset(td)
    print(prof.key_averages(group_by_input_shape=True).table(
        sort_by="self_cpu_time_total", row_limit=15, max_name_column_width=24, max_shapes_column_width=56))

    rates = {"env": [], "raw step": []}
    for _ in range(args.rounds):
        rates["env"].append(env_rate(B, args.steps))
        rates["raw step"].append(raw_rate(B, args.steps))
    for name, r in rates.items():
        print(f"{name:10s} best {max(r):10,.0f} env-steps/s   runs {[round(x) for x in r]}")
    print(f"load average at the end {os.getloadavg()[0]:.2f}")


if __name__ == "__main__":
    main()
