"""HEAT's hop at inference, node by node (C: heat.c)."""

def hop(rows: int, hidden: int, heads: int, attrs: int, embs: int, n_assoc: int, n_eta: int,
        slope: float, crow: int, order: int, src: int, dst: int, att_dst: int, att_src: int,
        msg: int, xp: int, eta_attr: int, w_emb_t: int, b_emb: int, wa_emb: int, a_type: int,
        w_lin_emb_t: int, b_lin: int, out: int) -> None:
    """HEAT's hop into ``rows`` destination nodes; the arguments after ``slope`` are the
    addresses of contiguous buffers, ``dst`` 0 where row i is node i (see heat.c)."""

def into(m: int, floors: int, n_assoc: int, n_eta: int, rows: int, assoc_src: int,
         assoc_order: int, assoc_crow: int, eta_node: int, eta_robot: int, first: int,
         crow: int, order: int, src: int) -> int:
    """The edges into ``m`` nodes ``rows``, in CSR order, written to ``crow``, ``order`` and
    ``src``; returns how many (addresses of contiguous int64 buffers; see heat.c)."""
