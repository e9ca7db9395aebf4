"""Throughput of HGATQNet on this machine: acting decisions/s and DQN gradient updates/s.

Measures, for hidden 64/128/256, both attention implementations (hand-written masked softmax vs
``torch.nn.functional.scaled_dot_product_attention``) and both dtypes (fp32, bf16 autocast with fp32
weights):

- acting: agent-decisions/s of the epsilon-greedy policy (no grad) at num_envs x N in {64x20, 1024x20},
  n = 120 PoIs, on UAV-recon worlds straight from reset;
- updates: gradient updates/s at minibatch 128 worlds x 20 UAVs (online + target forward, backward,
  Adam step), FLOPs per update (counted with ``torch.utils.flop_counter`` on the hand-written path)
  against the matmul FLOP/s measured in the same run for the model's GEMM shapes;
- bf16 vs fp32 with the same weights and batch: differences in Q-values, loss and gradient direction.

Timings are the median over repeated calls. The machine may be shared: each run records the load
average, and ``--threads 1`` gives figures that stay stable while another process holds a core.
``python -m benchmarks.model_throughput [--quick] [--threads 1 2]
[--out benchmarks/results/model_throughput/model_throughput.json]``
"""
from __future__ import annotations

import argparse
import copy
import os
import statistics
import sys
import time

import torch
from torch.utils.flop_counter import FlopCounterMode
from torchrl.envs.utils import ExplorationType, set_exploration_type

from benchmarks.common import RESULTS, command, machine, write_json
from torchrl_hgat.envs import UAVReconEnv
from torchrl_hgat.modules import HGATQNet, egreedy_policy

HIDDEN = (64, 128, 256)
DTYPES = ("fp32", "bf16")
IMPLS = ("manual", "sdpa", "auto")
ACT_SIZES = ((64, 20), (1024, 20))
N_POIS = 120
MINIBATCH = 128
GAMMA = 0.95


def timed(fns: dict, min_calls: int, min_seconds: float) -> dict:
    """Median/min seconds per call of each ``fns[name]``, called in turn (round robin) after a warm-up.

    Interleaving exposes every variant to the same background load, so their ratios stay fair on a
    shared machine even when the absolute times drift.
    """
    for fn in fns.values():
        fn()
    times = {name: [] for name in fns}
    start = time.perf_counter()
    while min(map(len, times.values())) < min_calls or time.perf_counter() - start < min_seconds * len(fns):
        for name, fn in fns.items():
            t0 = time.perf_counter()
            fn()
            times[name].append(time.perf_counter() - t0)
    return {name: {"median_s": statistics.median(t), "min_s": min(t), "calls": len(t)} for name, t in times.items()}


def matmul_tflops(m: int, k: int, n: int, dtype: torch.dtype, seconds: float) -> float:
    """Measured TFLOP/s of an ``[m, k] @ [k, n]`` matmul (median over calls)."""
    a, b = torch.randn(m, k, dtype=dtype), torch.randn(k, n, dtype=dtype)
    t = timed({"mm": lambda: a @ b}, 5, seconds)["mm"]
    return 2 * m * k * n / t["median_s"] / 1e12


def uav_batch(num_envs: int, n_uavs: int, hidden: int, seed: int = 0):
    """A transition batch ``[num_envs]`` from UAV-recon worlds at reset, random actions, random states h, h'."""
    env = UAVReconEnv(num_envs=num_envs, n_uavs=n_uavs, n_pois=N_POIS, seed=seed)
    td = env.rand_step(env.reset())
    g = torch.Generator().manual_seed(seed)
    td["uav", "hidden"] = 0.1 * torch.randn(num_envs, n_uavs, hidden, generator=g)
    td["next", "uav", "hidden"] = 0.1 * torch.randn(num_envs, n_uavs, hidden, generator=g)
    return env, td


def make_net(env, hidden: int, dtype: str, impl: str) -> HGATQNet:
    torch.manual_seed(0)
    return HGATQNet.from_env(env, group="uav", hidden=hidden, dtype=dtype, attn_impl=impl)


def dqn_loss(net, target, td):
    """Eq. 12-13 on a transition batch: mean over agents of (r + gamma max Q' - Q)^2."""
    q_all = net(td.select(*net.in_keys, strict=False))["uav", "action_value"]
    with torch.no_grad():
        nxt = td["next"].select(*target.in_keys, strict=False)
        q_next = target(nxt)["uav", "action_value"].max(-1, keepdim=True).values
    y = td["next", "uav", "reward"] + GAMMA * (~td["next", "terminated"]).unsqueeze(-1) * q_next
    q = q_all.gather(-1, td["uav", "action"].unsqueeze(-1))
    return torch.nn.functional.mse_loss(q, y), q_all


def update_fn(net, target, opt, td):
    def update():
        loss, _ = dqn_loss(net, target, td)
        opt.zero_grad(set_to_none=True)
        loss.backward()
        opt.step()
    return update


def bench_acting(args) -> list[dict]:
    rows = []
    for num_envs, n_uavs in ACT_SIZES:
        for hidden in HIDDEN:
            env, td = uav_batch(num_envs, n_uavs, hidden)
            td = td.exclude("next")
            fns = {}
            for dtype in DTYPES:
                for impl in IMPLS:
                    policy = egreedy_policy(make_net(env, hidden, dtype, impl), eps_init=0.3)

                    def act(policy=policy):
                        with torch.no_grad(), set_exploration_type(ExplorationType.RANDOM):
                            policy(td.copy())

                    fns[dtype, impl] = act
            for (dtype, impl), t in timed(fns, args.calls, args.seconds).items():
                rows.append({"num_envs": num_envs, "n_uavs": n_uavs, "hidden": hidden, "dtype": dtype,
                             "attn_impl": impl, **t, "decisions_per_s": num_envs * n_uavs / t["median_s"]})
                print(f"act {num_envs}x{n_uavs} H={hidden} {dtype} {impl}: "
                      f"{rows[-1]['decisions_per_s']:.0f} decisions/s", flush=True)
    return rows


def count_update_flops(env, td, hidden: int) -> int:
    net = make_net(env, hidden, "fp32", "manual")
    target = copy.deepcopy(net).requires_grad_(False)
    update = update_fn(net, target, torch.optim.Adam(net.parameters(), 1e-3), td)
    with FlopCounterMode(display=False) as counter:
        update()
    return counter.get_total_flops()


def model_gemm_shapes(hidden: int, td) -> list[tuple[int, int, int]]:
    """The model's largest GEMMs at this minibatch: GRU input, f_G, observed-PoI keys/values."""
    rows = MINIBATCH * td["uav", "state"].shape[1]
    seen_pois = int(td["uav", "obs_mask", "poi"].any(-2).sum(-1).max())
    return [(rows, 2 * hidden, 3 * hidden), (rows, 2 * hidden, hidden), (MINIBATCH * seen_pois, hidden, 2 * hidden)]


def bench_updates(args) -> tuple[list[dict], list[dict]]:
    rows, matmul = [], []
    for hidden in HIDDEN:
        env, td = uav_batch(MINIBATCH, 20, hidden)
        flops = count_update_flops(env, td, hidden)
        peak = {}
        for dtype, tdtype in (("fp32", torch.float32), ("bf16", torch.bfloat16)):
            shapes = model_gemm_shapes(hidden, td)
            measured = [matmul_tflops(*s, tdtype, args.seconds / 2) for s in shapes]
            peak[dtype] = max(measured)
            matmul.append({"hidden": hidden, "dtype": dtype,
                           "shapes": [{"m": m, "k": k, "n": n, "tflops": f} for (m, k, n), f in zip(shapes, measured)],
                           "best_tflops": peak[dtype]})
        fns = {}
        for dtype in DTYPES:
            for impl in IMPLS:
                net = make_net(env, hidden, dtype, impl)
                target = copy.deepcopy(net).requires_grad_(False)
                fns[dtype, impl] = update_fn(net, target, torch.optim.Adam(net.parameters(), 1e-3), td)
        for (dtype, impl), t in timed(fns, args.calls, args.seconds).items():
            achieved = flops / t["median_s"] / 1e12
            rows.append({"hidden": hidden, "dtype": dtype, "attn_impl": impl, **t,
                         "updates_per_s": 1.0 / t["median_s"], "flops_per_update": flops,
                         "achieved_tflops": achieved, "matmul_tflops_measured": peak[dtype],
                         "fraction_of_matmul_peak": achieved / peak[dtype]})
            print(f"update H={hidden} {dtype} {impl}: {rows[-1]['updates_per_s']:.2f} updates/s, "
                  f"{flops / 1e9:.1f} GFLOP, {achieved:.3f} of {peak[dtype]:.3f} TFLOP/s", flush=True)
    return rows, matmul


def bench_precision() -> list[dict]:
    """bf16 autocast vs fp32, same weights and batch: Q-values, loss and gradient direction."""
    rows = []
    for hidden in HIDDEN:
        env, td = uav_batch(MINIBATCH, 20, hidden, seed=1)
        result = {}
        for dtype in DTYPES:
            net = make_net(env, hidden, dtype, "manual")
            loss, q = dqn_loss(net, copy.deepcopy(net).requires_grad_(False), td)
            loss.backward()
            loss = loss.detach()
            grad = torch.cat([p.grad.flatten() for p in net.parameters()])
            result[dtype] = (q.detach(), loss.item(), grad)
        (q32, l32, g32), (q16, l16, g16) = result["fp32"], result["bf16"]
        rows.append({"hidden": hidden,
                     "q_max_abs_diff": float((q16 - q32).abs().max()),
                     "q_mean_abs_diff": float((q16 - q32).abs().mean()),
                     "q_max_abs": float(q32.abs().max()),
                     "greedy_action_agreement": float((q16.argmax(-1) == q32.argmax(-1)).float().mean()),
                     "loss_fp32": l32, "loss_bf16": l16, "loss_rel_diff": abs(l16 - l32) / abs(l32),
                     "grad_cosine": float(torch.nn.functional.cosine_similarity(g16, g32, dim=0)),
                     "grad_norm_ratio": float(g16.norm() / g32.norm())})
        print(f"precision H={hidden}: {rows[-1]}", flush=True)
    return rows


def fastest(rows: list[dict], key: str) -> dict:
    """Per (hidden, dtype): the attention implementation with the higher ``key``."""
    out = {}
    for r in rows:
        name = f"H{r['hidden']}_{r['dtype']}" + (f"_{r['num_envs']}x{r['n_uavs']}" if "num_envs" in r else "")
        if name not in out or r[key] > out[name][key]:
            out[name] = {"attn_impl": r["attn_impl"], key: r[key]}
    return out


def run(args, other_load: float) -> dict:
    """All measurements at the current thread count; ``other_load``: 1-min load average before we started."""
    load_before, started = os.getloadavg(), time.time()
    updates, matmul = bench_updates(args)
    acting = bench_acting(args)
    threads = torch.get_num_threads()
    return {
        "threads": threads, "load_average_before": load_before,
        # other processes' load plus our threads vs the cores: oversubscribed runs are several times
        # slower (threads wait on preempted peers)
        "oversubscribed": other_load + threads > (os.cpu_count() or 1) + 0.5,
        "load_average_after": os.getloadavg(), "wall_s": time.time() - started,
        "updates": updates, "matmul": matmul, "acting": acting,
        "fastest_attn_impl": {"updates": fastest(updates, "updates_per_s"),
                              "acting": fastest(acting, "decisions_per_s")},
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="fewer and shorter repetitions")
    parser.add_argument("--threads", type=int, nargs="+", default=[torch.get_num_threads()],
                        help="torch intra-op thread counts to measure (default: torch's)")
    parser.add_argument("--out", default=str(RESULTS / "model_throughput" / "model_throughput.json"))
    args = parser.parse_args()
    args.calls, args.seconds = (3, 0.5) if args.quick else (7, 2.0)
    other_load = os.getloadavg()[0]
    block = machine()
    runs = []
    for threads in args.threads:
        torch.set_num_threads(threads)
        runs.append(run(args, other_load))
    result = {
        "command": command("model_throughput", sys.argv[1:]), "machine": block,
        "settings": {"n_pois": N_POIS, "minibatch_worlds": MINIBATCH, "update_n_uavs": 20, "gamma": GAMMA,
                     "heads": 4, "n_hops": 1, "quick": args.quick, "timing": "median seconds per call",
                     "attn_impl_auto_rule": "manual for bf16 on CPU when gradients flow, sdpa otherwise"},
        "runs": runs,
        "precision_bf16_vs_fp32": bench_precision(),
    }
    print(f"wrote {write_json(args.out, result)}")


if __name__ == "__main__":
    main()
