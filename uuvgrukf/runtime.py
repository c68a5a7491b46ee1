"""Process-wide settings applied once per stage: thread counts (DESIGN §10 "Threads")."""

from __future__ import annotations

import os

_limits = None  # keep the threadpoolctl limiter alive for the life of the process
_applied: int | None = None


def resolve_threads(threads: int | None, parallel_job: bool) -> int:
    """``threads`` if set; otherwise 1 inside a parallel sweep job, else every core."""
    if threads is not None:
        return threads
    return 1 if parallel_job else (os.cpu_count() or 1)


def apply_threads(n: int, torch: bool = False) -> None:
    """Set BLAS/OpenMP threads (threadpoolctl) and, with ``torch=True``, torch's intra-op threads.

    torch is imported only when asked for, so stages without a GRU never load it.
    """
    global _limits, _applied
    from threadpoolctl import threadpool_limits

    _applied = n
    _limits = threadpool_limits(limits=n)
    os.environ["OMP_NUM_THREADS"] = str(n)
    if torch:
        import torch as _torch

        _torch.set_num_threads(n)


def applied_threads() -> int | None:
    """The thread count the current stage applied (None outside a stage)."""
    return _applied
