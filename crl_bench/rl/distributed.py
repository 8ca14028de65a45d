"""Decentralised distributed PPO (DD-PPO, Wijmans et al. 2020) through ``torchrun``.

Every worker process runs its own envs and collects its own rollouts; after each backward pass the
gradients of the policy (and of a method's representation) are averaged over the workers with an
all-reduce, so all workers take the same optimiser step and their weights stay identical. Weights
are broadcast from rank 0 at the start (and after a resume, every worker loads rank 0's
checkpoint). Only rank 0 writes metrics, checkpoints and the exported encoder.

Run it with ``torchrun --nproc_per_node N -m crl_bench.cli pretrain ...`` (or ``run``): the
process group is set up from torchrun's environment variables (``RANK``, ``WORLD_SIZE``,
``LOCAL_RANK``, ``MASTER_ADDR``/``MASTER_PORT``), over NCCL when the learner is on CUDA and gloo
on CPU. Without those variables everything here is a no-op for a single process. Left out: DD-PPO's
preemption of straggling workers (every worker waits for the slowest at each all-reduce).
"""

from __future__ import annotations

import os
from dataclasses import dataclass

import torch
import torch.distributed as dist


@dataclass(frozen=True)
class DistContext:
    """Where this process stands in the job (a single process: rank 0 of 1)."""

    rank: int = 0
    world_size: int = 1
    local_rank: int = 0

    @property
    def enabled(self) -> bool:
        """More than one worker."""
        return self.world_size > 1

    @property
    def is_main(self) -> bool:
        """The worker that writes files (rank 0)."""
        return self.rank == 0


def init_from_environment(device: str = "auto") -> DistContext:
    """Join the torchrun job described by the environment (no-op without ``WORLD_SIZE`` > 1).

    ``device``: the learner's device setting; ``cuda`` (or ``auto`` with a GPU) selects NCCL and
    this worker's GPU ``LOCAL_RANK``, otherwise gloo.
    """
    world = int(os.environ.get("WORLD_SIZE", "1"))
    if world <= 1:
        return DistContext()
    rank, local = int(os.environ["RANK"]), int(os.environ.get("LOCAL_RANK", "0"))
    use_cuda = torch.cuda.is_available() and device in ("auto", "cuda")
    if not dist.is_initialized():
        if use_cuda:
            torch.cuda.set_device(local)
        dist.init_process_group(backend="nccl" if use_cuda else "gloo")
    return DistContext(rank, world, local)


def context() -> DistContext:
    """The current job (rank 0 of 1 unless a process group is initialised)."""
    if dist.is_available() and dist.is_initialized():
        return DistContext(dist.get_rank(), dist.get_world_size(), int(os.environ.get("LOCAL_RANK", "0")))
    return DistContext()


def worker_seed(seed: int) -> int:
    """A per-worker seed: workers must see different episodes (rank 0 keeps ``seed``)."""
    return int(seed) + 7919 * context().rank


def broadcast_module(module: torch.nn.Module) -> None:
    """Copy rank 0's parameters and buffers to every worker."""
    if not context().enabled:
        return
    for t in list(module.parameters()) + list(module.buffers()):
        dist.broadcast(t.data, src=0)


def average_gradients(params) -> None:
    """All-reduce the mean of the gradients of ``params`` over the workers (in one flat buffer).

    Call after ``backward()`` and before clipping, so every worker clips and steps identically.
    A parameter without a gradient counts as a zero gradient.
    """
    if not context().enabled:
        return
    params = [p for p in params if p.requires_grad]
    if not params:
        return
    grads = [p.grad if p.grad is not None else torch.zeros_like(p) for p in params]
    flat = torch.cat([g.reshape(-1) for g in grads])
    dist.all_reduce(flat, op=dist.ReduceOp.SUM)
    flat /= context().world_size
    offset = 0
    for p in params:
        n = p.numel()
        p.grad = flat[offset: offset + n].view_as(p).clone()
        offset += n


def optimizer_params(optimizer: torch.optim.Optimizer) -> list[torch.Tensor]:
    """Every parameter an optimiser updates."""
    return [p for group in optimizer.param_groups for p in group["params"]]


def barrier() -> None:
    """Wait for every worker (no-op for one process)."""
    if context().enabled:
        dist.barrier()

