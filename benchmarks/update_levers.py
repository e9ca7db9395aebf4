"""What one HGAT-VB update costs, by op, and each candidate lever as a ratio measured in one process (issue 24).

    python benchmarks/update_levers.py [--repeats 12] [--out benchmarks/results/update_levers]

One HGAT-VB learner at the reproduction's recipe (UAV recon N = 20, hidden 128, minibatch 128, fp32, one torch
thread) is built once per lever from the same seed, so every lever starts from the same weights; a replay buffer
is filled with one 3,200-frame collector batch of the random policy, and the same minibatches go through every
lever. A timed step is the loss's forward and backward (what ``update/forward`` and ``update/backward`` time),
measured in thread CPU seconds (``time.thread_time``, so time the process spends waiting for a core does not
count); levers alternate, and the median over ``--repeats`` steps is kept. Exactness: each lever's loss and
gradients on the first minibatch against the base's (max absolute difference).

Levers (a lever that cannot run records why):

- ``base``: dense masks, SDPA attention (``model.attention=dense model.attn_impl=auto``), today's default;
- ``manual attention``: the hand-written masked softmax (``model.attn_impl=manual``);
- ``sparse attention``: segment softmax over neighbour lists, senders kept only where observed (``model.attention=sparse``);
- ``torch.compile``: the network core compiled on fixed shapes (``torch.compile(core.forward_observed)``), the
  data-dependent drop of unobserved entities outside it (``core.observed``) with their count rounded up to
  ``COMPILE_MULTIPLE``, so a handful of shapes compile once each (warm-up: six minibatches, before the timing).

Also recorded: the base step's self time by op class (GEMM: ``mm``/``addmm``/``bmm``; attention: SDPA's kernels;
``cat``, what per-part matmuls would remove; ``copy_``; the rest) from ``torch.profiler``, and the GFLOP/s of a standalone ``[2560, 128] x [128, 256]`` GEMM (the
update's commonest shape) on this core, which bounds what removing overhead can give.
Writes ``update_levers.json`` and ``update_levers.png`` (time per step by lever) with the command, the machine
(``lscpu`` model and flags, cores, load) and the versions.
"""
from __future__ import annotations

import argparse
import functools
import json
import os
import platform
import statistics
import subprocess
import sys
import time
from pathlib import Path

import torch

from torchrl_hgat.bookkeeping import versions
from torchrl_hgat.config import parse_overrides
from torchrl_hgat.train import build_learners, check_config, make_collector

# HGAT-VB at lr 1e-3, 32 updates per batch and a target copy every 5 updates: the settings of the committed result
FIRST_RECIPE = ("training.lr=1e-3", "training.updates_per_batch=32", "algo.target_update_interval=5")
RECIPE = ["env=uav_recon", "env.n_uavs=20", "algo=hgat_vb", *FIRST_RECIPE, "model.hidden=128", "model.dtype=fp32",
          "model.frame=absolute", "env.num_envs=32", "training.frames_per_batch=3200", "training.batch_size=128",
          "training.seed=0", "training.threads=1", "training.logger=none"]
LEVERS = {"base": [], "manual attention": ["model.attn_impl=manual"], "sparse attention": ["model.attention=sparse"],
          "torch.compile": []}
COMPILE_MULTIPLE = 16


def compile_core(core) -> None:
    """``core.forward`` = the drop of unobserved entities (count rounded up to ``COMPILE_MULTIPLE``), then the
    compiled fixed-shape rest."""
    compiled = torch.compile(core.forward_observed, dynamic=False)

    def forward(states, obs_masks, comm_mask, h=None):
        return compiled(*core.observed(states, obs_masks, COMPILE_MULTIPLE), comm_mask, h)

    core.forward = forward


def machine() -> dict:
    try:
        out = subprocess.run(["lscpu"], capture_output=True, text=True, check=True).stdout
        fields = dict(line.split(":", 1) for line in out.splitlines() if ":" in line)
        model, flags = fields.get("Model name", "").strip(), fields.get("Flags", "").split()
    except (OSError, subprocess.CalledProcessError):
        model, flags = platform.processor(), []
    return {"model": model, "flags": [f for f in flags if f.startswith(("avx", "amx", "fma"))],
            "cores": os.cpu_count(), "load_average": os.getloadavg()}


def fill_buffer(cfg, algorithm, nets):
    """A replay buffer holding one collector batch of the random policy (epsilon 1)."""
    buffer = algorithm.replay_buffer()
    collector, shutdown = make_collector(cfg, functools.partial(algorithm.make_env, nets),
                                         algorithm.collection_policy(nets, 1.0), cfg.training.frames_per_batch, seed=0)
    groups = list(nets)
    scratch = [("next", g, "episode_reward") for g in groups] + [(g, "episode_reward") for g in groups]
    for data in collector:
        buffer.extend(data.exclude(*scratch, ("next", "metrics"), "metrics", "collector").reshape(-1))
    shutdown()
    return buffer


def build(extra: list[str]):
    """The ``uav`` learner of the recipe with ``extra`` overrides, from seed 0."""
    cfg = parse_overrides(RECIPE + extra)
    algorithm = check_config(cfg)
    torch.manual_seed(0)
    nets = algorithm.build_networks(cfg.env.make(num_envs=1, seed=0))
    return cfg, algorithm, nets, build_learners(algorithm, nets)["uav"]


def step(learner, batch) -> torch.Tensor:
    """Loss forward and backward; returns the loss (gradients left in the parameters)."""
    learner.optimizer.zero_grad(set_to_none=True)
    loss = learner.loss(batch)["loss_qvalue"]
    loss.backward()
    return loss.detach()


def gemm_gflops(repeats: int = 30) -> float:
    w, x = torch.randn(256, 128), torch.randn(2560, 128)
    for _ in range(3):
        torch.nn.functional.linear(x, w)
    times = []
    for _ in range(repeats):
        start = time.thread_time()
        torch.nn.functional.linear(x, w)
        times.append(time.thread_time() - start)
    return 2 * 2560 * 128 * 256 / statistics.median(times) / 1e9


def op_classes(learner, batches) -> dict:
    """Self CPU time share of GEMMs, SDPA, ``cat``, ``copy_`` and the rest over a few base steps."""
    from torch.profiler import profile

    with profile() as prof:
        for b in batches:
            step(learner, b)
    totals = {"gemm": 0.0, "attention": 0.0, "cat": 0.0, "copy": 0.0, "other": 0.0}
    for e in prof.key_averages():
        if not e.key.startswith("aten::"):
            continue
        kind = "gemm" if e.key in ("aten::mm", "aten::addmm", "aten::bmm") else \
            "attention" if "scaled_dot_product" in e.key else \
            "cat" if e.key == "aten::cat" else "copy" if e.key == "aten::copy_" else "other"
        totals[kind] += e.self_cpu_time_total
    whole = sum(totals.values())
    return {k: v / whole for k, v in totals.items()}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--repeats", type=int, default=12, help="timed steps per lever (median kept)")
    parser.add_argument("--out", default="benchmarks/results/update_levers", help="output folder")
    args = parser.parse_args()
    torch.set_num_threads(1)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    cfg, algorithm, nets, _ = build([])
    buffer = fill_buffer(cfg, algorithm, nets)
    batches = [buffer.sample() for _ in range(6)]

    learners, failed = {}, {}
    for name, extra in LEVERS.items():
        learner = build(extra)[3]
        try:
            if name == "torch.compile":
                compile_core(learner.loss.value_network.core)
                for b in batches:  # compiles every shape the timed steps meet
                    step(learner, b)
            step(learner, batches[0])
            learners[name] = learner
        except Exception as err:  # noqa: BLE001 - recorded as the lever's outcome
            message = str(err).splitlines()[-1].replace(str(Path(torch.__file__).parent), "torch")
            failed[name] = f"{type(err).__name__}: {message[:300]}"
            print(f"{name}: cannot run ({failed[name]})", flush=True)

    base_loss = step(learners["base"], batches[0])
    base_grads = [p.grad.clone() for p in learners["base"].params]
    exact = {}
    for name, learner in learners.items():
        loss = step(learner, batches[0])
        exact[name] = {"loss_abs_diff": float((loss - base_loss).abs()),
                       "grad_max_abs_diff": max(float((p.grad - g).abs().max()) for p, g in zip(learner.params, base_grads))}
    times = {name: [] for name in learners}
    for r in range(args.repeats + 2):
        for name, learner in learners.items():
            start = time.thread_time()
            step(learner, batches[r % len(batches)])
            if r >= 2:
                times[name].append(time.thread_time() - start)
    base_s = statistics.median(times["base"])
    levers = {name: {"seconds_per_step": statistics.median(ts), "ratio_to_base": base_s / statistics.median(ts),
                     **exact[name]} for name, ts in times.items()}
    result = {"command": "python " + " ".join([Path(sys.argv[0]).as_posix(), *sys.argv[1:]]), "recipe": RECIPE,
              "machine": machine(), "versions": versions(), "threads": torch.get_num_threads(),
              "levers": levers, "cannot_run": failed, "base_op_share": op_classes(learners["base"], batches[:3]),
              "gemm_gflops_2560x128x256": gemm_gflops()}
    (out / "update_levers.json").write_text(json.dumps(result, indent=2))
    for name, lever in levers.items():
        print(f"{name:18s} {lever['seconds_per_step'] * 1000:7.1f} ms/step  x{lever['ratio_to_base']:.2f}  "
              f"|dloss| {lever['loss_abs_diff']:.1e}  |dgrad| {lever['grad_max_abs_diff']:.1e}")
    print("base op share", {k: round(v, 3) for k, v in result["base_op_share"].items()},
          f"GEMM {result['gemm_gflops_2560x128x256']:.1f} GFLOP/s", "load", result["machine"]["load_average"])

    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(6, 3))
    names = list(levers)
    ax.barh(names, [levers[n]["seconds_per_step"] * 1000 for n in names])
    for i, n in enumerate(names):
        ax.text(levers[n]["seconds_per_step"] * 1000, i, f" x{levers[n]['ratio_to_base']:.2f}", va="center")
    ax.set_xlabel("thread CPU ms per loss forward + backward (median)")
    ax.set_title(f"HGAT-VB update, N = 20, fp32, 1 thread ({result['machine']['model'][:40]})", fontsize=8)
    fig.tight_layout()
    fig.savefig(out / "update_levers.png", dpi=120)
    print(f"wrote {out / 'update_levers.json'} and update_levers.png")


if __name__ == "__main__":
    main()
