"""DDP set-up for ``torchrun --nproc_per_node=N -m vsvio train …`` (and plain one process).

torchrun exports ``RANK``, ``WORLD_SIZE`` and ``LOCAL_RANK`` (and the rendezvous address) to
every worker; without them the run is a single process. The backend is nccl for CUDA
devices and gloo for CPU.
"""

from __future__ import annotations

import logging
import os
from dataclasses import dataclass

import torch
import torch.distributed as dist

from vsvio.errors import TrainingError

logger = logging.getLogger(__name__)


@dataclass(frozen=True)
class DistInfo:
    """Where this process sits in the job.

    Attributes:
        rank: global rank (0 writes logs and checkpoints).
        world_size: number of processes.
        local_rank: rank on this node (picks the CUDA device).
        device: the torch device this process trains on.
        owns_group: :func:`setup` created the process group (so :func:`teardown` ends it).
    """

    rank: int = 0
    world_size: int = 1
    local_rank: int = 0
    device: torch.device = torch.device("cpu")
    owns_group: bool = False

    @property
    def is_main(self) -> bool:
        """Rank 0, the only process that writes files."""
        return self.rank == 0

    @property
    def distributed(self) -> bool:
        """More than one process."""
        return self.world_size > 1


def setup(device: str = "cpu") -> DistInfo:
    """Initialise the process group when launched by torchrun; pick this rank's device.

    Args:
        device: ``cpu``, ``cuda`` or ``cuda:N``. Under torchrun, ``cuda`` becomes
            ``cuda:LOCAL_RANK``.
    """
    world_size = int(os.environ.get("WORLD_SIZE", "1"))
    rank = int(os.environ.get("RANK", "0"))
    local_rank = int(os.environ.get("LOCAL_RANK", "0"))
    if device.startswith("cuda"):
        if not torch.cuda.is_available():
            raise TrainingError(f"train.device is {device!r} but CUDA is not available")
        torch_device = torch.device(f"cuda:{local_rank}" if world_size > 1 else device)
        torch.cuda.set_device(torch_device)
    else:
        torch_device = torch.device(device)
    owns = False
    if world_size > 1 and not dist.is_initialized():
        backend = "nccl" if torch_device.type == "cuda" else "gloo"
        dist.init_process_group(backend=backend)
        owns = True
        logger.info("process group: rank %d of %d, backend %s", rank, world_size, backend)
    return DistInfo(rank, world_size, local_rank, torch_device, owns_group=owns)


def teardown(info: DistInfo) -> None:
    """Destroy the process group if :func:`setup` created it (a caller's group stays)."""
    if info.owns_group and dist.is_initialized():
        dist.destroy_process_group()


def barrier(info: DistInfo) -> None:
    """Wait for every rank (no-op in a single process)."""
    if info.distributed:
        dist.barrier()


def any_rank(flag: bool, info: DistInfo) -> bool:
    """True on every rank when ``flag`` is true on any rank (used to stop all at one step)."""
    if not info.distributed:
        return flag
    value = torch.tensor([1.0 if flag else 0.0], device=info.device)
    dist.all_reduce(value, op=dist.ReduceOp.MAX)
    return bool(value.item() > 0)


def sum_across(values: torch.Tensor, info: DistInfo) -> torch.Tensor:
    """Element-wise sum of ``values`` over all ranks (a copy; the input is unchanged)."""
    out = values.detach().clone().to(info.device)
    if info.distributed:
        dist.all_reduce(out, op=dist.ReduceOp.SUM)
    return out.cpu()


def gather_objects(obj: object, info: DistInfo) -> list[object]:
    """Every rank's ``obj``, in rank order (a one-item list in a single process)."""
    if not info.distributed:
        return [obj]
    out: list[object] = [None] * info.world_size
    dist.all_gather_object(out, obj)
    return out


def broadcast_object(obj: object, info: DistInfo) -> object:
    """Rank 0's ``obj`` on every rank (used to share rank 0's checks of the run folder)."""
    if not info.distributed:
        return obj
    box = [obj]
    dist.broadcast_object_list(box, src=0)
    return box[0]
