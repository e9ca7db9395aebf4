"""torchrl_hgat: hierarchical graph attention multi-agent RL on TorchRL."""
__version__ = "0.1.0"
