"""model.dtype: explicit dtypes pass through; auto follows the measured bf16/fp32 matmul speed, probed once."""
import pytest
import torch

from torchrl_hgat.config.model import (
    BF16_MIN_SPEEDUP,
    _bf16_speedup,
    bf16_speedup,
    describe_dtype_choice,
    resolve_dtype,
)


@pytest.mark.parametrize("device", ["cpu", "cuda"])
@pytest.mark.parametrize("dtype", ["fp32", "bf16"])
def test_explicit_dtypes_pass_through(dtype, device):
    assert resolve_dtype(dtype, device) == dtype
    assert describe_dtype_choice(dtype, device) == f"model.dtype={dtype}"


def test_auto_follows_the_measured_ratio_and_the_threshold(capsys):
    ratio = bf16_speedup()
    assert 0 < ratio < 100
    chosen = resolve_dtype("auto", "cpu")
    assert chosen == ("bf16" if ratio >= BF16_MIN_SPEEDUP else "fp32")
    assert describe_dtype_choice("auto") == f"model.dtype=auto -> {chosen} (bf16 matmul {ratio:.2f}x fp32 on this CPU)"
    assert capsys.readouterr().out == ""


def test_probe_is_cached_and_leaves_the_global_rng_alone():
    """Measured once per thread count (the dtypes' speeds are benchmarks/model_throughput.py's)."""
    _bf16_speedup.cache_clear()
    torch.manual_seed(0)
    expected = torch.rand(3)
    torch.manual_seed(0)
    first = bf16_speedup()
    assert torch.equal(torch.rand(3), expected)
    assert bf16_speedup() == first and resolve_dtype("auto") == resolve_dtype("auto")
    assert _bf16_speedup.cache_info().misses == 1


def test_probe_is_measured_per_thread_count():
    threads = torch.get_num_threads()
    bf16_speedup()
    try:
        torch.set_num_threads(1 if threads > 1 else 2)
        bf16_speedup()
    finally:
        torch.set_num_threads(threads)
    assert _bf16_speedup.cache_info().currsize >= 2


def test_auto_on_cuda_keeps_asking_cuda():
    expected = "bf16" if torch.cuda.is_available() and torch.cuda.is_bf16_supported() else "fp32"
    assert resolve_dtype("auto", "cuda") == expected == resolve_dtype("auto", "cuda:0")
