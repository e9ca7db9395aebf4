"""BenchMARL integration: this package's envs as BenchMARL tasks and HGAT as a BenchMARL model (docs/benchmarl.md).

Needs BenchMARL 1.5.2 installed without its torchrl pin (``pip install --no-deps benchmarl==1.5.2`` after
``pip install -e ".[benchmarl]"``); importing this module applies :mod:`._compat` first.
"""
try:
    from . import _compat
    _compat.alias_sync_data_collector()
    import benchmarl  # noqa: F401
except ImportError as err:
    raise ImportError(f"torchrl_hgat.benchmarl needs BenchMARL ({err}): pip install -e \".[benchmarl]\" && "
                      f"pip install --no-deps benchmarl==1.5.2") from err
_compat.lenient_q_value_modules()

from .model import Hgat, HgatConfig, load_hgat_weights  # noqa: E402
from .tasks import TorchrlHgatClass, TorchrlHgatTask, VmasEntityClass, VmasEntityTask  # noqa: E402

__all__ = ["Hgat", "HgatConfig", "TorchrlHgatClass", "TorchrlHgatTask", "VmasEntityClass", "VmasEntityTask",
           "load_hgat_weights"]
