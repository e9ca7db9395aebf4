"""Model component: the HGAT network of docs/network.md (defaults = paper Sec. 6.1)."""
from __future__ import annotations

import functools
import time
from dataclasses import asdict, dataclass

from ._field import option

BF16_MIN_SPEEDUP = 1.3
"""``model.dtype=auto`` picks bf16 on a CPU only where a bf16 matmul runs at least this many times as fast as fp32."""

MODELS = ("auto", "hgat", "mlp", "dgn")
"""``model=NAME``: ``auto`` the algorithm's own network, ``hgat`` the HGAT networks, ``mlp`` a parameter-shared MLP on
the flat observation, ``dgn`` DGN's relation convolutions (a Q-network); each algorithm declares the names it trains
(``Algorithm.models``, docs/training.md)."""

CRITIC_MODELS = ("auto", "hgat", "mlp")
"""``critic_model=NAME``, the critic's network where an algorithm has one: ``auto`` the one ``model=`` gives, ``hgat``,
``mlp``; each algorithm declares the names it trains (``Algorithm.critic_models``)."""


@dataclass
class ModelConfig:
    """HGAT encoder, observation and communication attention, GRU core."""

    name: str = option("auto", "network (set with model=NAME): auto = the algorithm's own, hgat, mlp, dgn",
                       choices=MODELS)
    critic: str = option("auto", "the critic's network where the algorithm has one (set with critic_model=NAME): "
                                 "auto = the one model= gives, hgat, mlp", choices=CRITIC_MODELS)
    hidden: int = option(128, "width of the encoders, attention, GRU and FC layers (the paper: 256; 128 learns "
                                      "more per CPU-second)", min=1)
    heads: int = option(4, "attention heads per HGAT layer", min=1)
    n_hops: int = option(1, "stacked communication layers (message hops)", min=1)
    obs_hgat: bool = option(True, "ablation: False replaces the observation HGAT with the agent's own embedding")
    comm: bool = option(True, "ablation: False removes communication")
    gru: bool = option(True, "ablation: False replaces the GRU with an FC layer")
    dtype: str = option("auto", "compute dtype: bf16 runs under autocast with fp32 weights (fp32 is the reference); "
                                f"auto = bf16 where a bf16 matmul is measured >= {BF16_MIN_SPEEDUP}x as fast as fp32 "
                                "on this CPU (or on a CUDA device with bf16), else fp32; bf16 exists for hgat_vb and "
                                "hgat_ac only (the other algorithms run fp32: auto gives fp32, bf16 is refused)",
                        choices=("auto", "fp32", "bf16"))
    attn_impl: str = option("auto", "masked attention kernel: auto picks the faster for the dtype", choices=("auto", "manual", "sdpa"))
    attention: str = option("auto", "dense: masked attention on [N, n] masks; sparse: segment softmax over neighbour "
                                    "lists (thousands of agents); auto: dense where the env emits masks, sparse where "
                                    "it emits none (env.masks)", choices=("auto", "dense", "sparse"))
    normalize_states: bool = option(True, "the network scales entity states to about [-1, 1] (env.state_scale())")
    frame: str = option("auto", "inputs of the HGAT networks: absolute (the paper: every entity's state in the "
                                "world frame) or egocentric (other entities relative to the agent, messages with the "
                                "sender's relative position, the walls as the agent's own border distances in units "
                                "of the observation range; no absolute position; docs/network.md); auto: egocentric "
                                "where the algorithm's networks read it (the HGAT ones), absolute elsewhere",
                        choices=("auto", "absolute", "egocentric"))

    def kwargs(self, device: str = "cpu") -> dict:
        """Keyword arguments of :class:`~torchrl_hgat.modules.HGATQNet` and friends (every field but ``name`` and
        ``critic``), ``dtype`` resolved."""
        kwargs = {k: v for k, v in asdict(self).items() if k not in ("name", "critic")}
        return {**kwargs, "dtype": resolve_dtype(self.dtype, device)}


def bf16_speedup() -> float:
    """fp32 time / bf16 time of a 512×512 CPU matmul at the current torch thread count (measured once per count)."""
    import torch

    return _bf16_speedup(torch.get_num_threads())


@functools.lru_cache(maxsize=None)
def _bf16_speedup(threads: int) -> float:
    """Fastest fp32 over fastest bf16 run of a 512×512 matmul, interleaved, at least 5 of each and until 0.2 s
    (at most 50); the minimum ignores the first calls' set-up and runs slowed by other jobs. ``threads`` (torch's
    thread count, which the timings depend on) is the cache key."""
    import torch

    gen = torch.Generator().manual_seed(0)  # leaves the global RNG (and so the training's seeding) alone
    a, b = torch.randn(512, 512, generator=gen), torch.randn(512, 512, generator=gen)
    operands = [(a.to(dtype), b.to(dtype)) for dtype in (torch.float32, torch.bfloat16)]
    best = [float("inf"), float("inf")]
    end = time.perf_counter() + 0.2
    for i in range(50):
        for k, (x, y) in enumerate(operands):
            start = time.perf_counter()
            torch.mm(x, y)
            best[k] = min(best[k], time.perf_counter() - start)
        if i >= 4 and time.perf_counter() > end:
            break
    return best[0] / best[1]


def resolve_dtype(dtype: str, device: str = "cpu") -> str:
    """``"fp32"``/``"bf16"`` as given; ``"auto"`` -> ``"bf16"`` on a CUDA device with bf16, or on a CPU where
    :func:`bf16_speedup` is at least :data:`BF16_MIN_SPEEDUP`; else ``"fp32"``."""
    if dtype != "auto":
        return dtype
    if str(device).startswith("cuda"):
        import torch

        return "bf16" if torch.cuda.is_available() and torch.cuda.is_bf16_supported() else "fp32"
    return "bf16" if bf16_speedup() >= BF16_MIN_SPEEDUP else "fp32"


def describe_dtype_choice(dtype: str, device: str = "cpu") -> str:
    """One line saying which dtype ``model.dtype=<dtype>`` runs in on ``device`` and, for auto on a CPU, why."""
    chosen = resolve_dtype(dtype, device)
    if dtype != "auto":
        return f"model.dtype={chosen}"
    if str(device).startswith("cuda"):
        return f"model.dtype=auto -> {chosen} ({'CUDA bf16 supported' if chosen == 'bf16' else 'no CUDA bf16'})"
    return f"model.dtype=auto -> {chosen} (bf16 matmul {bf16_speedup():.2f}x fp32 on this CPU)"
