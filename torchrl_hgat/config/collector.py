"""Collector component: where the frames are collected, in this process or by Ray workers."""
from __future__ import annotations

from dataclasses import dataclass

from ._field import option


@dataclass
class CollectorConfig:
    """Collection backend (training always runs in this process)."""

    backend: str = option("local", "local: one TorchRL Collector in this process; ray: collector.num_workers Ray "
                                   "workers (TorchRL's RayCollector), each simulating env.num_envs / num_workers "
                                   "worlds with the latest weights (needs pip install -e \".[ray]\")",
                          choices=("local", "ray"))
    num_workers: int = option(2, "Ray workers (backend=ray); env.num_envs must be a multiple of it", min=1)
    ray_address: str = option("", "address of a running Ray cluster (HEAD:6379); empty: start a local Ray instance "
                                  "of num_workers * worker_threads CPUs", empty_ok=True)
    worker_threads: int = option(1, "torch threads of each Ray worker (the CPUs it reserves)", min=1)
