"""The floor as a network of queues (C: network.c)."""

def leave(n: int, robots: int, floors: int, node: int, start: int, dur: int, first: int,
          servers: int, out: int, wait: int) -> None:
    """Every stay's leave time and wait, written to ``out`` and ``wait`` (addresses of
    contiguous buffers; see network.c)."""
