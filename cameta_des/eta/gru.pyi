"""The ETA decoder's recurrence at inference, fused (C: gru.c)."""

def recur(steps: int, hidden: int, attrs: int, floors: int, active: int, edges: int,
          robot: int, node: int, attr: int, w_1t: int, b_1: int, w_2t: int, b_2: int,
          up: int, w_ih_t: int, b_ih: int, w_fed: int, w_hh_t: int, b_hh: int, w_head: int,
          b_head: float, state0: int, delay0: int, actual: int, known: int, states: int,
          delays: int, threads: int) -> None:
    """Every step of the decoder's GRU cell for every robot, from the eta edges' attributes
    on (the edge updater included); the arguments after ``floors`` are the addresses of
    contiguous buffers (see gru.c)."""
