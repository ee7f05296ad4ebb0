"""Multi-process training under ``torchrun``: process group set-up, batch sharding, metrics.

``torchrun --nproc-per-node N -m humos_sim.cli train ...`` sets RANK, WORLD_SIZE, LOCAL_RANK
(and MASTER_ADDR/MASTER_PORT); without them training runs in one process. The backend is
NCCL for CUDA devices and gloo for the CPU (tests).
"""

from __future__ import annotations

import contextlib
import dataclasses
import os
from typing import Iterator

import torch
import torch.distributed as dist


@dataclasses.dataclass(frozen=True)
class DistInfo:
    """Where this process sits in the job."""

    rank: int = 0
    world_size: int = 1
    local_rank: int = 0

    @property
    def distributed(self) -> bool:
        return self.world_size > 1

    @property
    def is_main(self) -> bool:
        """Rank 0 writes checkpoints, logs and progress bars."""
        return self.rank == 0


def env_dist_info() -> DistInfo:
    """RANK / WORLD_SIZE / LOCAL_RANK from the environment (torchrun), else a single process."""
    try:
        rank = int(os.environ.get("RANK", "0"))
        world = int(os.environ.get("WORLD_SIZE", "1"))
        local = int(os.environ.get("LOCAL_RANK", str(rank)))
    except ValueError as exc:
        raise ValueError(f"RANK/WORLD_SIZE/LOCAL_RANK must be integers: {exc}") from None
    if not 0 <= rank < world:
        raise ValueError(f"RANK={rank} is outside WORLD_SIZE={world}")
    return DistInfo(rank=rank, world_size=world, local_rank=local)


@contextlib.contextmanager
def distributed_session(device_type: str) -> Iterator[DistInfo]:
    """Join the process group when launched by torchrun (no-op in a single process).

    A group this call creates is destroyed on exit; one that already existed (the caller's)
    is left as it was.
    """
    info = env_dist_info()
    created = info.distributed and not dist.is_initialized()
    if created:
        backend = "nccl" if device_type == "cuda" else "gloo"
        if device_type == "cuda":
            torch.cuda.set_device(info.local_rank)
        dist.init_process_group(backend=backend, rank=info.rank, world_size=info.world_size)
    try:
        yield info
    finally:
        if created and dist.is_initialized():
            dist.destroy_process_group()


def shard(batch_size: int, info: DistInfo) -> slice:
    """This rank's share of a global batch: every ``world_size``-th item from ``rank``."""
    if batch_size < info.world_size:
        raise ValueError(f"train.batch_size ({batch_size}) must be >= the number of processes ({info.world_size})")
    return slice(info.rank, batch_size, info.world_size)


def mean_across_ranks(values: dict[str, float], info: DistInfo, device: torch.device) -> dict[str, float]:
    """Average scalar metrics over ranks (identity in a single process)."""
    if not info.distributed or not values:
        return values
    keys = sorted(values)
    t = torch.tensor([values[k] for k in keys], dtype=torch.float64, device=device)
    dist.all_reduce(t)
    return {k: float(v) / info.world_size for k, v in zip(keys, t.tolist())}


def barrier(info: DistInfo) -> None:
    if info.distributed:
        dist.barrier()
