"""The ETA decoder's recurrence at inference, fused (C: gru.c)."""

def recur(steps: int, hidden: int, active: int, edges: int, w_ih_t: int, b_ih: int,
          w_fed: int, w_hh_t: int, b_hh: int, w_head: int, b_head: float, state0: int, delay0: int,
          actual: int, known: int, states: int, delays: int, threads: int) -> None:
    """Every step of the decoder's GRU cell for every robot; the other arguments are the
    addresses of contiguous buffers (see gru.c)."""
