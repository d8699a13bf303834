"""Data-parallel training over processes: ``torchrun --nproc-per-node N -m gaitspan ...``.

Every rank runs its own envs (its own seed) and its own replay buffer, and holds a full copy of the
networks. The copies start equal (``broadcast_parameters`` from rank 0) and stay equal because every
optimiser step uses the gradients averaged over the ranks (``all_reduce_gradients``, or
``average_gradients_before_step`` which hooks it in front of ``optimizer.step``). Running observation
normalisers must see the same data on every rank: update them with ``all_gather_cat(obs)``. Only the
main rank logs and writes checkpoints (``is_main``).

Without torchrun's environment variables everything here degrades to a single process (rank 0 of 1)
and the collectives are no-ops, so the same training code runs unchanged in one process.
"""

from __future__ import annotations

import os
from collections.abc import Iterable
from dataclasses import dataclass

import torch
import torch.distributed as dist
from torch import nn

# Rank r trains with seed + r * RANK_SEED_STRIDE: ranks differ, and runs with nearby base seeds
# (0, 1, 2, ...) do not share a rank's stream.
RANK_SEED_STRIDE = 10_000


@dataclass(frozen=True)
class DistInfo:
    """This process's place in the torchrun group (a single process: rank 0 of 1, no backend)."""
    rank: int
    world_size: int
    local_rank: int
    device: torch.device  # this rank's device: cuda:<local_rank> with GPUs, else cpu
    backend: str | None  # None: single process, no process group


def init_distributed(backend: str | None = None, timeout_s: float = 600.0) -> DistInfo:
    """Join the process group torchrun describes (RANK, WORLD_SIZE, LOCAL_RANK, MASTER_ADDR, MASTER_PORT).

    backend: nccl when CUDA is available, else gloo. On CUDA each rank uses GPU ``LOCAL_RANK``.
    Without WORLD_SIZE (or with WORLD_SIZE=1) no group is formed.
    """
    world = int(os.environ.get("WORLD_SIZE", "1"))
    local_rank = int(os.environ.get("LOCAL_RANK", "0"))
    cuda = torch.cuda.is_available()
    device = torch.device(f"cuda:{local_rank}") if cuda else torch.device("cpu")
    if cuda:
        torch.cuda.set_device(device)
    if world == 1:
        return DistInfo(0, 1, local_rank, device, None)
    backend = backend or ("nccl" if cuda else "gloo")
    if not dist.is_initialized():
        from datetime import timedelta

        kwargs = {"device_id": device} if backend == "nccl" else {}
        dist.init_process_group(backend, init_method="env://", timeout=timedelta(seconds=timeout_s), **kwargs)
    return DistInfo(dist.get_rank(), dist.get_world_size(), local_rank, device, backend)


def is_distributed() -> bool:
    """Whether a process group of more than one rank is initialised."""
    return dist.is_available() and dist.is_initialized() and dist.get_world_size() > 1


def rank() -> int:
    """This process's rank (0 without a process group)."""
    return dist.get_rank() if is_distributed() else 0


def world_size() -> int:
    """The number of ranks (1 without a process group)."""
    return dist.get_world_size() if is_distributed() else 1


def is_main() -> bool:
    """True on the rank that logs, prints and writes checkpoints."""
    return rank() == 0


def rank_seed(seed: int) -> int:
    """This rank's seed for envs and exploration noise (rank 0 keeps ``seed``)."""
    return seed + rank() * RANK_SEED_STRIDE


def shutdown() -> None:
    """Destroy the process group, if one is initialised."""
    if dist.is_available() and dist.is_initialized():
        dist.destroy_process_group()


def _tensors(source: nn.Module | Iterable[torch.Tensor], buffers: bool) -> list[torch.Tensor]:
    if isinstance(source, nn.Module):
        return list(source.parameters()) + (list(source.buffers()) if buffers else [])
    return list(source)


@torch.no_grad()
def broadcast_parameters(source: nn.Module | Iterable[torch.Tensor], src: int = 0) -> None:
    """Copy rank ``src``'s parameters (and a module's buffers, e.g. normaliser statistics) to every rank."""
    if not is_distributed():
        return
    for tensor in _tensors(source, buffers=True):
        dist.broadcast(tensor.data, src)


@torch.no_grad()
def all_reduce_gradients(source: nn.Module | Iterable[torch.Tensor]) -> None:
    """Replace each gradient by its mean over the ranks, in one collective over a flat buffer.

    All ranks must call it at the same point with the same parameters having gradients (data parallel:
    same networks, same losses); parameters whose ``grad`` is None are skipped.
    """
    if not is_distributed():
        return
    grads = [p.grad for p in _tensors(source, buffers=False) if p.grad is not None]
    if not grads:
        return
    flat = torch.cat([g.reshape(-1) for g in grads])
    dist.all_reduce(flat, op=dist.ReduceOp.SUM)
    flat /= world_size()
    offset = 0
    for g in grads:
        g.copy_(flat[offset : offset + g.numel()].view_as(g))
        offset += g.numel()


def average_gradients_before_step(*optimizers: torch.optim.Optimizer) -> list:
    """Average the gradients of each optimiser's parameters over the ranks right before every ``step()``.

    For training code that calls ``optimizer.step()`` itself (FastSAC does). Gradient clipping done
    before ``step()`` then acts on each rank's own gradients; the averaged result is still the same on
    every rank. Returns the hook handles (``handle.remove()`` to undo).
    """

    def hook(optimizer: torch.optim.Optimizer, args, kwargs) -> None:
        all_reduce_gradients(p for group in optimizer.param_groups for p in group["params"])

    return [opt.register_step_pre_hook(hook) for opt in optimizers]


def all_gather_cat(tensor: torch.Tensor) -> torch.Tensor:
    """Every rank's ``tensor`` (same shape on all ranks) concatenated along dim 0, in rank order."""
    if not is_distributed():
        return tensor
    parts = [torch.empty_like(tensor) for _ in range(world_size())]
    dist.all_gather(parts, tensor.contiguous())
    return torch.cat(parts, dim=0)


def all_reduce_mean(tensor: torch.Tensor) -> torch.Tensor:
    """The mean of ``tensor`` over the ranks (a new tensor; for logging metrics)."""
    if not is_distributed():
        return tensor
    out = tensor.detach().clone()
    dist.all_reduce(out, op=dist.ReduceOp.SUM)
    return out / world_size()


@torch.no_grad()
def max_divergence(source: nn.Module | Iterable[torch.Tensor]) -> float:
    """Largest absolute difference of any parameter or buffer between this rank and rank 0 (0.0: in sync)."""
    if not is_distributed():
        return 0.0
    tensors = [t.detach().reshape(-1).double() for t in _tensors(source, buffers=True) if t.is_floating_point()]
    if not tensors:
        return 0.0
    flat = torch.cat(tensors)
    reference = flat.clone()
    dist.broadcast(reference, 0)
    local = (flat - reference).abs().max()
    dist.all_reduce(local, op=dist.ReduceOp.MAX)
    return float(local)


def local_device(device: str | None) -> str | None:
    """The simulation device of this rank: as given, else ``cuda:<local rank>`` under torchrun on a GPU machine."""
    if device is not None or not is_distributed() or not torch.cuda.is_available():
        return device
    return f"cuda:{int(os.environ.get('LOCAL_RANK', 0))}"
