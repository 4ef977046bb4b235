"""HEAT's hop and the decoder's recurrence at inference, in C (``heat.c``, ``gru.c``): the
model's weights and a batch's buffers as contiguous float32, each checked where it is handed
over (``kernels.address``). Without a build the model runs PyTorch's operations instead."""

from __future__ import annotations

import torch
from torch import nn
from torch_geometric.nn import HEATConv

from .kernels import address, refuse
from .tensors import Tensors
from .terms import NodeTerms

try:  # the decoder's recurrence in C (setup.py builds it; PyTorch operations without it)
    from .gru import recur as fused_recur
except ImportError:
    fused_recur = None  # type: ignore[assignment]
try:  # HEAT's hop at inference in C (the same: PyTorch operations without it)
    from .heat import hop as fused_hop
except ImportError:
    fused_hop = None  # type: ignore[assignment]


def hop_takes(hidden: int, heads: int, eta_edges: int) -> bool:
    """Whether heat.c computes this hop (built, at inference, widths it takes)."""
    return (fused_hop is not None and not torch.is_grad_enabled() and hidden % 8 == 0
            and hidden <= 512 and heads <= 8 and eta_edges > 0)


def recur_takes(hidden: int) -> bool:
    """Whether gru.c runs this recurrence (built, at inference, widths it takes)."""
    return (fused_recur is not None and not torch.is_grad_enabled()
            and hidden % 8 == 0 and hidden <= 512)


def hop(conv: HEATConv, heads: int, hid: int, t: Tensors, message_attr: torch.Tensor,
        terms: NodeTerms, rows: torch.Tensor | None,
        csr: tuple[torch.Tensor, torch.Tensor, torch.Tensor], a_type: torch.Tensor
        ) -> torch.Tensor:
    """``EtaModel.heat`` at inference: each destination node's edges in one pass (``csr``:
    their CSR, as ``heat`` finds it; ``a_type``: each edge type's attention term;
    ``message_attr``: the eta edge attributes HEAT's messages read)."""
    n_type = conv.edge_type_emb.weight.shape[1]
    crow, order, src = (x.to(torch.int64).contiguous() for x in csr)
    dst = None if rows is None else rows.to(torch.int64).contiguous()
    m = int(crow.shape[0]) - 1
    emb, wa, wl = conv.edge_attr_emb, conv.att.weight, conv.lin.weight

    def bias(layer: nn.Module, width: int) -> torch.Tensor:  # (PyG's may have none)
        b = getattr(layer, "bias", None)
        return b if isinstance(b, torch.Tensor) else wa.new_zeros(width)

    (att_dst, att_src, msg, xp, attr, w_emb_t, b_emb, wa_emb, a_type, w_lin_emb_t,
     b_lin) = (x.detach().float().contiguous() for x in (  # (alive while C reads them)
         terms.att_dst, terms.att_src, terms.msg, terms.xp, message_attr, emb.weight.T,
         bias(emb, int(emb.weight.shape[0])), wa[:, 2 * hid + n_type:], a_type,
         wl[:, hid:].T, bias(conv.lin, hid)))
    out = xp.new_empty((m, heads * hid))
    # what heat.c reads: n nodes' terms, each row's edges crow[i]:crow[i + 1] of order
    # and src (joint edge ids, source nodes), E eta edges' attributes
    k, n, edges = "heat.hop", int(xp.shape[0]), int(order.shape[0])
    n_assoc, n_eta, attrs, embs = (t.assoc_edges, int(attr.shape[0]), int(attr.shape[1]),
                                   int(w_emb_t.shape[1]))
    if dst is None and m > n:  # (row i is node i)
        raise refuse(k, "crow", f"at most {n + 1} entries (row i is node i, of {n})",
                     f"{m + 1}")
    fused_hop(m, hid, heads, attrs, embs, n_assoc, n_eta, float(conv.negative_slope),
              address(k, "crow", crow, "int64", (m + 1,), within=(0, edges + 1)),
              address(k, "order", order, "int64", (None,),
                      within=(0, n_assoc + 2 * n_eta)),
              address(k, "src", src, "int64", (edges,), within=(0, n)),
              0 if dst is None else address(k, "dst", dst, "int64", (m,), within=(0, n)),
              address(k, "att_dst", att_dst, "float32", (n, heads)),
              address(k, "att_src", att_src, "float32", (n, heads)),
              address(k, "msg", msg, "float32", (n, hid)),
              address(k, "xp", xp, "float32", (n, hid)),
              address(k, "eta_attr", attr, "float32", (n_eta, attrs)),
              address(k, "w_emb_t", w_emb_t, "float32", (attrs, embs)),
              address(k, "b_emb", b_emb, "float32", (embs,)),
              address(k, "wa_emb", wa_emb, "float32", (heads, embs)),
              address(k, "a_type", a_type, "float32", (3, heads)),
              address(k, "w_lin_emb_t", w_lin_emb_t, "float32", (embs, hid)),
              address(k, "b_lin", b_lin, "float32", (hid,)),
              address(k, "out", out, "float32", (m, heads * hid)))
    return out


def recur(cell: nn.GRUCell, head: nn.Linear,
          edge_layers: tuple[nn.Linear, torch.Tensor, torch.Tensor], up: torch.Tensor,
          t: Tensors, edges: torch.Tensor, state: torch.Tensor, delay: torch.Tensor,
          active: list[int], fed: tuple[torch.Tensor, torch.Tensor] | None, threads: int
          ) -> tuple[torch.Tensor, torch.Tensor]:
    """``EtaModel.edges`` (of ``edges``, from the updater's parts ``up``) then its
    recurrence, at inference: every step in one pass over each robot's row, the edge updater
    included, the robots shared out among ``threads`` threads (the decoding of the
    1000-robot one-shot dispatch: 30.8 s against 43.8 s as PyTorch operations).
    ``edge_layers``: the eta edge encoder's first layer and the folded product after it."""
    hid = int(cell.hidden_size)
    first, w_2t, b_2 = edge_layers
    n_out = int(edges.shape[0])
    states, delays = up.new_empty((n_out, hid)), up.new_empty(n_out)
    steps = torch.tensor([n for n in active if n > 0], dtype=torch.int64)
    edge_ids, robot, node = (x.to(torch.int64).contiguous()
                             for x in (edges, t.eta_robot, t.eta_node))
    actual, known = (None, None) if fed is None else (
        fed[0].float().contiguous(), fed[1].to(torch.bool).contiguous())
    (attr, w_1t, b_1, w_2t, b_2, up, w_ih_t, b_ih, w_fed, w_hh_t, b_hh, w_head, state,
     delay) = (x.detach().float().contiguous() for x in (  # (alive while C reads them)
         t.eta_attr, first.weight.T, first.bias, w_2t, b_2, up, cell.weight_ih[:, :hid].T,
         cell.bias_ih, cell.weight_ih[:, hid], cell.weight_hh.T, cell.bias_hh,
         head.weight[0], state, delay))
    # what gru.c reads: step k's rows are the first steps[k] robots' (of the R' of
    # ``state``), step-major, each on eta edge edge_ids[row] (of E), whose robot's and
    # node's rows of ``up`` it adds (robots after the F floor nodes)
    k, n_eta, attrs, floors = "gru.recur", int(attr.shape[0]), int(attr.shape[1]), t.floors
    rows, robots, nodes = int(steps.sum()), int(state.shape[0]), int(up.shape[0])
    fused_recur(len(steps), hid, attrs, floors,
                address(k, "active", steps, "int64", (len(steps),), within=(0, robots + 1),
                        order="falling"),
                address(k, "edges", edge_ids, "int64", (rows,), within=(0, n_eta)),
                address(k, "robot", robot, "int64", (n_eta,), within=(0, nodes - floors)),
                address(k, "node", node, "int64", (n_eta,), within=(0, floors)),
                address(k, "attr", attr, "float32", (n_eta, attrs)),
                address(k, "w_1t", w_1t, "float32", (attrs, hid)),
                address(k, "b_1", b_1, "float32", (hid,)),
                address(k, "w_2t", w_2t, "float32", (hid, hid)),
                address(k, "b_2", b_2, "float32", (hid,)),
                address(k, "up", up, "float32", (nodes, hid)),
                address(k, "w_ih_t", w_ih_t, "float32", (hid, 3 * hid)),
                address(k, "b_ih", b_ih, "float32", (3 * hid,)),
                address(k, "w_fed", w_fed, "float32", (3 * hid,)),
                address(k, "w_hh_t", w_hh_t, "float32", (hid, 3 * hid)),
                address(k, "b_hh", b_hh, "float32", (3 * hid,)),
                address(k, "w_head", w_head, "float32", (hid,)),
                float(head.bias.detach()[0]),
                address(k, "state0", state, "float32", (robots, hid)),
                address(k, "delay0", delay, "float32", (robots,)),
                0 if actual is None else address(k, "actual", actual, "float32", (rows,)),
                0 if known is None else address(k, "known", known, "bool", (rows,)),
                address(k, "states", states, "float32", (rows, hid)),
                address(k, "delays", delays, "float32", (rows,)),
                threads)
    return states, delays


__all__ = ["fused_hop", "fused_recur", "hop", "hop_takes", "recur", "recur_takes"]
