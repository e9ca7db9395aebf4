"""Fixtures shared by test files."""
import importlib.util

import pytest

RAY_START_TIMEOUT_S = 240  # idle: ~15 s; a loaded 2-core machine: a few minutes


@pytest.fixture(scope="module")
def ray_instance():
    """A local Ray instance of 2 CPUs (and no GPU) for the module, shut down after it; skipped where Ray is missing
    or does not start."""
    if importlib.util.find_spec("ray") is None:
        pytest.skip('needs ray: pip install -e ".[ray]"')
    from torchrl_hgat.train import import_ray

    ray = import_ray()
    try:
        ray.init(address="local", num_cpus=2, num_gpus=0, include_dashboard=False, log_to_driver=False)
        ray.get(ray.remote(lambda: 1).remote(), timeout=RAY_START_TIMEOUT_S)
    except Exception as err:  # Ray's start-up fails in many ways (ports, /dev/shm, timeouts)
        if ray.is_initialized():
            ray.shutdown()
        pytest.skip(f"a local Ray instance did not start within {RAY_START_TIMEOUT_S} s: {type(err).__name__}: {err}")
    yield ray
    ray.shutdown()
