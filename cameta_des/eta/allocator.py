"""Keep the memory of freed tensors for the next ones (glibc's malloc).

A dispatch of the planner agent makes and frees some hundred tensors of 0.1-10 MB. By
default glibc maps the large ones afresh from the kernel and gives the memory back at every
free, so each new tensor pays a page fault per 4 KiB page touched: planning the 500 robots of
the standard scenario took 5.2 million page faults and 7.9 s of system time (of 88 s of CPU),
and 0.13 million and 0.65 s with the two settings below (``/usr/bin/time``, the same run).
Nothing is computed differently; the process keeps up to :data:`KEEP` bytes it no longer uses.
"""

from __future__ import annotations

import ctypes
import ctypes.util
import functools

M_TRIM_THRESHOLD, M_MMAP_THRESHOLD = -1, -3  # mallopt's parameters (malloc.h)
MMAP_THRESHOLD = 32 << 20  # blocks below this come from the heap (glibc's maximum)
KEEP = 1 << 30  # freed memory at the top of the heap is given back only beyond this


@functools.cache
def reuse_freed_memory() -> bool:
    """Set glibc's malloc to reuse freed blocks instead of returning them to the kernel (once
    per process); False where the C library has no ``mallopt`` (not glibc)."""
    name = ctypes.util.find_library("c")
    try:
        mallopt = ctypes.CDLL(name).mallopt if name else None
    except (OSError, AttributeError):
        mallopt = None
    if mallopt is None:
        return False
    return bool(mallopt(M_MMAP_THRESHOLD, MMAP_THRESHOLD) and mallopt(M_TRIM_THRESHOLD, KEEP))


__all__ = ["KEEP", "reuse_freed_memory"]
