"""Process-wide settings applied once per stage: thread counts (DESIGN §10 "Threads")."""

from __future__ import annotations

import os
from dataclasses import dataclass, field

_limits = None  # keep the threadpoolctl limiter alive for the life of the process
_threads: int | None = None  # the count apply_threads set (numba's loop reads it when it starts)


@dataclass(frozen=True)
class RunInfo:
    """How a stage was invoked, recorded in its outputs (``summary.json``) instead of guessed afterwards.

    ``overrides``: the run's command-line overrides (Hydra task overrides); ``sweep``: for a multirun job,
    ``{"keys": [swept keys], "values": {key: this job's value}}``, else None; ``threads``: the thread count
    the stage applied.
    """

    threads: int | None = None
    overrides: list[str] = field(default_factory=list)
    sweep: dict | None = None


def available_memory_bytes() -> int | None:
    """Memory the kernel says a new allocation can get without swapping (Linux ``MemAvailable``), else None."""
    try:
        with open("/proc/meminfo") as fh:
            for line in fh:
                if line.startswith("MemAvailable:"):
                    return int(line.split()[1]) * 1024
    except (OSError, ValueError, IndexError):
        pass
    try:
        return os.sysconf("SC_AVPHYS_PAGES") * os.sysconf("SC_PAGE_SIZE")
    except (ValueError, OSError, AttributeError):
        return None


def resolve_threads(threads: int | None, parallel_job: bool) -> int:
    """``threads`` if set; otherwise 1 inside a parallel sweep job, else every core."""
    if threads is not None:
        return threads
    return 1 if parallel_job else (os.cpu_count() or 1)


def apply_threads(n: int, torch: bool = False) -> None:
    """Set BLAS/OpenMP threads (threadpoolctl) and, with ``torch=True``, torch's intra-op threads.

    torch is imported only when asked for, so stages without a GRU never load it.
    """
    global _limits, _threads
    from threadpoolctl import threadpool_limits

    _threads = n

    _limits = threadpool_limits(limits=n)
    os.environ["OMP_NUM_THREADS"] = str(n)
    if torch:
        import torch as _torch

        _torch.set_num_threads(n)


def loop_threads(rows: int) -> int:
    """Threads for the compiled loop over ``rows`` batch rows: what :func:`apply_threads` set (every core when
    nothing did), never more rows than threads."""
    n = _threads if _threads is not None else (os.cpu_count() or 1)
    return max(1, min(n, rows))


def peak_rss_mb() -> float:
    """This process's peak resident memory so far [MB] (``getrusage``; Linux reports KiB)."""
    import resource
    import sys

    peak = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
    return peak / 1024.0 if sys.platform != "darwin" else peak / 2.0**20
