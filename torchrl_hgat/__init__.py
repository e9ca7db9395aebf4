"""torchrl_hgat: hierarchical graph attention multi-agent RL on TorchRL."""
__version__ = "0.6.0.dev0"
