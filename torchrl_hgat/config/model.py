"""Model component: the HGAT network of DESIGN.md §5 (defaults = paper Sec. 6.1)."""
from __future__ import annotations

from dataclasses import asdict, dataclass

from ._field import option


@dataclass
class ModelConfig:
    """HGAT encoder, observation and communication attention, GRU core."""

    hidden: int = option(256, "width of the encoders, attention, GRU and FC layers")
    heads: int = option(4, "attention heads per HGAT layer")
    n_hops: int = option(1, "stacked communication layers (message hops)")
    obs_hgat: bool = option(True, "ablation: False replaces the observation HGAT with the agent's own embedding")
    comm: bool = option(True, "ablation: False removes communication")
    gru: bool = option(True, "ablation: False replaces the GRU with an FC layer")
    dtype: str = option("auto", "compute dtype: bf16 runs under autocast with fp32 weights (fp32 is the reference); "
                                "auto = bf16 on a CPU with AMX (or a CUDA device with bf16), else fp32",
                        choices=("auto", "fp32", "bf16"))
    attn_impl: str = option("auto", "masked attention kernel: auto picks the faster for the dtype", choices=("auto", "manual", "sdpa"))
    normalize_states: bool = option(True, "the network scales entity states to about [-1, 1] (env.state_scale())")

    def kwargs(self, device: str = "cpu") -> dict:
        """Keyword arguments of :class:`~torchrl_hgat.modules.HGATQNet` and friends, ``dtype`` resolved."""
        return {**asdict(self), "dtype": resolve_dtype(self.dtype, device)}


def resolve_dtype(dtype: str, device: str = "cpu") -> str:
    """``"auto"`` -> ``"bf16"`` where bf16 matmuls are fast (AMX CPUs, CUDA with bf16), else ``"fp32"``."""
    if dtype != "auto":
        return dtype
    if str(device).startswith("cuda"):
        import torch

        return "bf16" if torch.cuda.is_available() and torch.cuda.is_bf16_supported() else "fp32"
    try:
        with open("/proc/cpuinfo") as f:
            return "bf16" if "amx_bf16" in f.read() else "fp32"
    except OSError:
        return "fp32"
