"""The multi-agent ETA model (paper, "Model architecture"), encode-process-decode.

Shapes (F floor nodes, R robots, E eta edges, A association edges, H = 64):

- encoders: floor (F, 10) -> (F, H); robot (R, 3, or 2 without the route load) -> (R, H);
  eta edge (E, 5) -> (E, H).
- process: one ``HEATConv`` hop over the joint graph (3 heads, concatenated): (F + R, H) ->
  (F + R, 3H). Edge types: association, eta (robot -> floor) and reverse (floor -> robot;
  without it a robot node would receive no message at all, only its own root weight).
- edge updater: eta edge ⊕ its robot ⊕ its floor node -> linear -> (E, H).
- decoder, recurrent over timestamps: a GRU cell per robot walks its route; at step k it reads
  the updated edge and the delay fed back from step k - 1 and emits the extra time spent before
  leaving node k (softplus: noise and conflicts only slow robots). The predicted leave time is
  the naive one plus the accumulated delay. **DMS** feeds back its own predicted delay, **IMS**
  the actual one (known in training; at inference IMS has only its predictions).

Message passing runs once per graph; only the decoder is recurrent (DESIGN.md's performance
notes: the exact recurrence, redoing the whole forward at every timestamp, costs ~3.7 s for
1000 robots on this CPU). That is the model trained, evaluated and shipped.
"""

from __future__ import annotations

import sys
import tempfile
import warnings
from pathlib import Path

import torch
from torch import nn
from torch.nn import functional as F
from torch_geometric.nn import HEATConv
from torch_geometric.utils import softmax as pyg_softmax

from . import fused
from .graph import FLOOR, ROBOT, ROBOT_DIM, ROUTE_LOAD, TIME_SCALE
from .queues import edge_dim, queue_kind
from .tensors import Tensors
from .terms import Decoded, NodeTerms, Resume

DELAY_SCALE = 10.0  # seconds of delay per model unit


def _drop_template_files() -> None:
    """PyG writes the ``propagate`` it renders for a layer class to a file in the temporary
    folder, imports it and leaves it there (``torch_geometric.template``, 2.8): a file for
    every process that builds a model, thousands after a sweep. The module is in memory once
    imported, so its file goes."""
    tmp = Path(tempfile.gettempdir()).resolve()
    for name, module in list(sys.modules.items()):
        where = getattr(module, "__file__", None)
        if not name.startswith("torch_geometric.") or where is None:
            continue
        path = Path(where)
        if path.parent.resolve() == tmp and path.name.startswith(f"{name}_"):
            path.unlink(missing_ok=True)


def _mlp(i: int, o: int) -> nn.Sequential:
    return nn.Sequential(nn.Linear(i, o), nn.ReLU(), nn.Linear(o, o))


class EtaModel(nn.Module):
    """Predicts when every robot leaves every node of its route (and so its arrival)."""

    def __init__(self, floor_dim: int = 10, hidden: int = 64, heads: int = 3,
                 method: str = "dms", route_load: bool = True, queue: str = "none",
                 queue_messages: bool = True) -> None:
        super().__init__()
        if method not in ("dms", "ims"):
            raise ValueError(f"method must be 'dms' or 'ims', not {method!r}")
        self.method = method
        self.hidden, self.heads, self.floor_dim = hidden, heads, floor_dim
        # ``route_load``: whether the robots' mean load along the route is an input. Without
        # it a candidate route changes far fewer robots' predictions (see predict.py).
        self.route_load = route_load
        self.robot_cols = list(range(ROBOT_DIM)) if route_load else [
            c for c in range(ROBOT_DIM) if c != ROUTE_LOAD]
        self.enc_floor = _mlp(floor_dim, hidden)
        # ``queue``: which queue features the eta edges carry (queues.QUEUE_KINDS)
        self.queue = queue_kind(queue)
        width = edge_dim(self.queue)
        # ``queue_messages``: whether HEAT's messages carry the queue features too; without,
        # only the edge updater reads them (into the decoder), so that a robot whose queue
        # features change changes no other robot's prediction, and its own only from the
        # changed edge on (see predict.py). ``message_cols``: the eta edge attributes HEAT
        # reads (the first ones).
        self.queue_messages = queue_messages or self.queue == "none"
        self.message_cols = width if self.queue_messages else edge_dim("none")
        self.enc_robot = _mlp(len(self.robot_cols), hidden)
        self.enc_eta = _mlp(width, hidden)
        self.conv = HEATConv(hidden, hidden, num_node_types=2, num_edge_types=3,
                             edge_type_emb_dim=8, edge_dim=self.message_cols,
                             edge_attr_emb_dim=16,
                             heads=heads, concat=True)
        _drop_template_files()
        wide = heads * hidden
        self.updater = nn.Linear(hidden + 2 * wide, hidden)
        self.h0 = nn.Linear(wide, hidden)
        self.cell = nn.GRUCell(hidden + 1, hidden)
        self.head = nn.Linear(hidden, 1)
        nn.init.constant_(self.head.bias, -3.0)  # about the mean delay: ~0.5 s a node

    def config(self) -> dict[str, object]:
        return {"floor_dim": self.floor_dim, "hidden": self.hidden, "heads": self.heads,
                "method": self.method, "route_load": self.route_load, "queue": self.queue,
                "queue_messages": self.queue_messages}

    def message_attr(self, t: Tensors) -> torch.Tensor:
        """The eta edge attributes HEAT's messages read, (E, ``message_cols``)."""
        attr = t.eta_attr
        return attr if int(attr.shape[1]) == self.message_cols else attr[:, :self.message_cols]

    def embed(self, t: Tensors, edges: torch.Tensor | None = None
              ) -> tuple[torch.Tensor, torch.Tensor]:
        """Encode and pass messages once: (updated eta edges (E, H), robots (R, 3H)). With
        ``edges`` (eta edge indices), only those edges, in that order."""
        h = self.nodes(t)
        return self.edges(t, h, edges), h[t.floors:]

    def nodes(self, t: Tensors, rows: torch.Tensor | None = None,
              terms: NodeTerms | None = None) -> torch.Tensor:
        """Every node after the encoders and one HEAT hop, (F + R, 3H); with ``rows`` (node
        indices, inference only), just those nodes; ``terms``: :meth:`node_terms` of ``t``,
        if the caller has them."""
        if self.training:  # PyG's layer (the reference; the same parameters as the fast path)
            n_assoc, attr = t.assoc_edges, self.message_attr(t)
            zeros = attr.new_zeros((n_assoc, int(attr.shape[1])))
            edge_attr = torch.cat([zeros, attr, attr])
            x = self.encode(t)
            return F.elu(self.conv(x, t.edge_index, t.node_type, t.edge_type, edge_attr))
        return F.elu(self.heat(t, terms if terms is not None else self.node_terms(t), rows))

    def encode(self, t: Tensors, floors: torch.Tensor | None = None,
               robots: torch.Tensor | None = None) -> torch.Tensor:
        """The node encoders, (F + R, H): every node, or the floor nodes ``floors`` then the
        robots ``robots`` (indices among each)."""
        x_floor, x_robot = t.x_floor, t.x_robot
        if not self.route_load:
            x_robot = x_robot[:, self.robot_cols]
        if floors is not None and robots is not None:
            x_floor, x_robot = x_floor[floors], x_robot[robots]
        return torch.cat([self.enc_floor(x_floor), self.enc_robot(x_robot)])

    def node_terms(self, t: Tensors, rows: torch.Tensor | None = None) -> NodeTerms:
        """What HEAT computes of each node alone (:class:`NodeTerms`), for every node or for
        ``rows`` (sorted node indices): a node's terms depend on its own features only."""
        n_floor = t.floors
        if rows is None:
            x, floor = self.encode(t), n_floor
        else:
            floor = int(torch.searchsorted(rows, n_floor))
            x = self.encode(t, rows[:floor], rows[floor:] - n_floor)
        conv, hid = self.conv, self.hidden
        lin, wa = conv.hetero_lin, conv.att.weight
        xp = torch.cat([x[:floor] @ lin.weight[FLOOR] + lin.bias[FLOOR],
                        x[floor:] @ lin.weight[ROBOT] + lin.bias[ROBOT]])
        return NodeTerms(xp, xp @ wa[:, :hid].T, xp @ wa[:, hid:2 * hid].T,
                         xp @ conv.lin.weight[:, :hid].T)

    def updater_parts(self, h: torch.Tensor, floors: int) -> torch.Tensor:
        """The edge updater's product of each node's HEAT output ``h`` (the first ``floors``
        rows floor nodes, the rest robots), (N, H), row for row."""
        w, hid, wide = self.updater.weight, self.hidden, self.heads * self.hidden
        return torch.cat([h[:floors] @ w[:, hid + wide:].T, h[floors:] @ w[:, hid:hid + wide].T])

    def edges(self, t: Tensors, h: torch.Tensor, edges: torch.Tensor | None = None,
              parts: torch.Tensor | None = None) -> torch.Tensor:
        """The edge updater on [eta edge, its robot, its floor node] (factored: a product per
        part, the eta edge's encoder's last layer and the updater's part for it folded into
        one), for ``edges`` (default all), (E', H); ``parts``: :meth:`updater_parts` of
        ``h``, if the caller has them."""
        up = parts if parts is not None else self.updater_parts(h, t.floors)
        attr, rob, node = t.eta_attr, t.eta_robot, t.eta_node
        if edges is not None:
            pick = torch.index_select
            attr, rob, node = pick(attr, 0, edges), pick(rob, 0, edges), pick(node, 0, edges)
        first, w_2t, b_2 = self.edge_layers()
        upd = torch.addmm(b_2, F.relu(first(attr), inplace=True), w_2t)
        upd += torch.index_select(up[t.floors:], 0, rob)
        upd += torch.index_select(up, 0, node)
        return F.relu(upd, inplace=True)  # (in place: nothing else holds these products)

    def edge_layers(self) -> tuple[nn.Linear, torch.Tensor, torch.Tensor]:
        """The eta edge's encoder's first layer, then its last layer and the updater's part
        for it folded into one product: its weights (H, H), to multiply from the right, and
        its bias."""
        first, last = self.enc_eta[0], self.enc_eta[2]
        assert isinstance(first, nn.Linear) and isinstance(last, nn.Linear)
        w_eta = self.updater.weight[:, :self.hidden]
        return first, (w_eta @ last.weight).T, torch.addmv(self.updater.bias, w_eta, last.bias)

    def heat(self, t: Tensors, terms: NodeTerms, rows: torch.Tensor | None = None
             ) -> torch.Tensor:
        """``self.conv(x, ...)`` computed per node where PyG computes per edge (for the
        destination nodes ``rows``, default all; ``terms``: :meth:`node_terms` of every
        node). The attention logit and the message of an edge are sums of a term of its
        source, one of its destination and one of the edge, so the wide per-edge
        concatenations become node-sized products (the node terms), and the weighted sums of
        messages become one sparse (CSR) product per head. Equal to PyG's output up to float
        rounding (tested), and faster; at inference faster still, in C (``fused.hop``:
        a one-shot dispatch of 1000 robots asks a few hundred nodes and some 20,000 edges at
        a time)."""
        conv, heads, hid = self.conv, self.heads, self.hidden
        n_eta, n = int(t.eta_attr.shape[0]), int(terms.xp.shape[0])
        slope = conv.negative_slope
        wa = conv.att.weight  # (heads, 2H + type emb + attr emb) over [x_i, x_j, type, attr]
        n_type = conv.edge_type_emb.weight.shape[1]
        a_type = F.leaky_relu(conv.edge_type_emb.weight, slope) @ wa[:, 2 * hid:2 * hid + n_type].T
        pick = torch.index_select  # (faster than indexing with a tensor)
        in_c = fused.hop_takes(hid, heads, n_eta)
        if rows is None:  # edges sorted by destination: node v's are crow[v]:crow[v + 1]
            crow, order, src = t.csr_crow, t.csr_order, t.csr_src
        else:  # the edges into ``rows``, in CSR order, and each one's row
            crow, order, src, dst_row = t.edges_into(rows, with_row=not in_c)
        if in_c:
            return fused.hop(conv, heads, hid, t, self.message_attr(t), terms, rows,
                             (crow, order, src), a_type)
        if rows is None:
            kind = t.csr_type
            dst = pick(t.edge_index[1], 0, order)
            dst_row, targets = dst, terms.xp
        else:
            assert dst_row is not None
            kind = t.edge_types(order)
            dst, targets = pick(rows, 0, dst_row), pick(terms.xp, 0, rows)
        # the edge attributes' embedding, of the edges used, in CSR order (association edges
        # have none: zero; an eta edge and its reverse share their eta edge's)
        n_assoc = t.assoc_edges
        is_eta = order >= n_assoc
        eta = torch.where(is_eta, (order - n_assoc) % max(n_eta, 1), 0)
        emb = F.leaky_relu(conv.edge_attr_emb(pick(self.message_attr(t), 0, eta)), slope)
        emb = emb * is_eta[:, None].to(emb.dtype)
        logit = F.leaky_relu(pick(terms.att_dst, 0, dst) + pick(terms.att_src, 0, src)
                             + pick(a_type, 0, kind) + emb @ wa[:, 2 * hid + n_type:].T, slope)
        m = int(targets.shape[0])
        alpha = pyg_softmax(logit, ptr=crow, num_nodes=m)  # (edges, heads), in CSR order
        # softmax weights add up to 1 at every node with an edge in (all of them: floors
        # have self-loops, robots their route), so the message bias comes once
        has_in = (crow[1:] > crow[:-1]).to(targets.dtype)[:, None]
        wl = conv.lin.weight  # the message: lin([x_j, attr emb])
        root = targets + has_in * conv.lin.bias
        at = torch.arange(int(order.shape[0]))  # the edges used, as columns
        out = []
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", UserWarning)  # "sparse CSR support is in beta"
            for k in range(heads):
                a = alpha[:, k].contiguous()
                by_src = torch.sparse_csr_tensor(crow, src, a, (m, n), check_invariants=False)
                by_edge = torch.sparse_csr_tensor(crow, at, a, (m, int(at.shape[0])),
                                                  check_invariants=False)
                out.append(by_src @ terms.msg + (by_edge @ emb) @ wl[:, hid:].T + root)
        return torch.stack(out, 1).view(m, heads * hid)

    def forward(self, t: Tensors, teacher: bool | None = None,
                robots: torch.Tensor | None = None, h: torch.Tensor | None = None
                ) -> torch.Tensor:
        """Predicted leave time of every eta edge, seconds, (E,). ``teacher`` (default: IMS
        while training) feeds back actual delays where the labels know them. With ``robots``
        (indices), only their edges are decoded (the others keep their naive times); ``h``
        is :meth:`nodes` of ``t`` if the caller has it already."""
        return self.decode(t, teacher, robots, h).out

    def decode(self, t: Tensors, teacher: bool | None = None,
               robots: torch.Tensor | None = None, h: torch.Tensor | None = None,
               resume: Resume | None = None, parts: torch.Tensor | None = None,
               threads: int | None = None) -> Decoded:
        """:meth:`forward`, with what the recurrence went through (:class:`Decoded`), and
        optionally ``resume``: robot ``robots[i]`` taken up at step ``resume.begin[i]`` of its
        route from the state and delay it had after the step before (inference); ``parts``:
        :meth:`updater_parts` of ``h``, if the caller has them; ``threads``: how many threads
        the recurrence in C shares the robots among (default: PyTorch's).

        The decoder takes robots longest (remaining) route first, so that at step k the robots
        still on their route are a prefix, and the edges in step-major order, so that step k's
        edges are one slice. The GRU cell is ``self.cell`` written out, its input projection
        of all edges computed at once (the input is the edge and the delay fed back)."""
        seq = t.seq if robots is None else torch.index_select(t.seq, 0, robots)
        if resume is not None:  # each robot's route from its own step on
            width = int(seq.shape[1])
            at_step = resume.begin[:, None] + torch.arange(width)
            seq = torch.where(at_step < width, seq.gather(1, at_step.clamp(max=width - 1)), -1)
        lengths = (seq >= 0).sum(1)
        order = torch.argsort(lengths, descending=True, stable=True)
        steps = torch.index_select(seq, 0, order).T  # (L, R')
        edges = steps[steps >= 0]  # step-major
        count = torch.bincount(lengths, minlength=int(steps.shape[0]) + 1)
        active = (count.flip(0).cumsum(0).flip(0)[1:]).tolist()  # robots with > k nodes
        if h is None:
            h = self.nodes(t)
        use_actual = (self.method == "ims" and self.training) if teacher is None else teacher
        actual = known = None
        if use_actual and t.label is not None and t.mask is not None:
            actual = ((t.label - t.eta_naive) / DELAY_SCALE).float()[edges]
            known = t.mask[edges]
        cell, hid = self.cell, self.hidden
        rob = h[t.floors:] if robots is None else torch.index_select(h[t.floors:], 0, robots)
        if resume is None:
            state = torch.tanh(self.h0(rob))
            delay = h.new_zeros(int(state.shape[0]))
        else:  # the initial state only of the robots taken up at their first step
            later = resume.begin > 0
            fresh = torch.nonzero(~later)[:, 0]
            state = resume.state.index_copy(
                0, fresh, torch.tanh(self.h0(torch.index_select(rob, 0, fresh))))
            delay = torch.where(later, resume.delay, 0.0)
        state, delay = torch.index_select(state, 0, order), torch.index_select(delay, 0, order)
        fed = None if actual is None or known is None else (actual, known)
        if fused.recur_takes(hid):
            up = parts if parts is not None else self.updater_parts(h, t.floors)
            all_states, delays = fused.recur(
                cell, self.head, self.edge_layers(), up, t, edges, state, delay, active, fed,
                threads if threads is not None else torch.get_num_threads())
        else:
            upd = self.edges(t, h, edges, parts)
            gate_in = torch.addmm(cell.bias_ih, upd, cell.weight_ih[:, :hid].T)  # (E', 3H)
            all_states, delays = self._recur(gate_in, state, delay, active, fed)
        n_out = int(edges.shape[0])
        out = h.new_zeros(int(t.eta_naive.shape[0]))
        if n_out:
            out = out.index_put((edges,), delays)
        return Decoded(t.eta_naive + out.double() * DELAY_SCALE, edges, all_states, delays)

    def _recur(self, gate_in: torch.Tensor, state: torch.Tensor, delay: torch.Tensor,
               active: list[int], fed: tuple[torch.Tensor, torch.Tensor] | None
               ) -> tuple[torch.Tensor, torch.Tensor]:
        """The GRU cell's recurrence, PyTorch operations (differentiable): the state (E', H)
        and accumulated delay (E',) after every edge of ``gate_in`` (its input's product
        with the edge part of the input weights, biased; step-major, step k's edges the
        first ``active[k]`` robots). ``fed``: the actual delays and where they are known,
        fed back instead of the predicted ones (IMS teacher forcing)."""
        cell, hid = self.cell, self.hidden
        # (a column of the weights, copied: a strided operand makes every step's
        # broadcast product 6x slower)
        w_fed, w_hh = cell.weight_ih[:, hid].contiguous(), cell.weight_hh.T
        w_head, b_head = self.head.weight[0], self.head.bias[0]
        values, states, at = [], [], 0
        for n in active:  # robots past their route's end drop off the tail
            if n == 0:
                break
            gh = torch.addmm(cell.bias_hh, state[:n], w_hh)
            gi = torch.addcmul(gate_in[at:at + n], delay[:n, None], w_fed)
            rz = torch.sigmoid(gi[:, :2 * hid] + gh[:, :2 * hid])
            c = torch.tanh(torch.addcmul(gi[:, 2 * hid:], rz[:, :hid], gh[:, 2 * hid:]))
            state = torch.lerp(c, state[:n], rz[:, hid:])
            delay = delay[:n] + F.softplus(torch.mv(state, w_head) + b_head)
            values.append(delay)
            states.append(state)
            if fed is not None:  # IMS: the actual delay goes on
                delay = torch.where(fed[1][at:at + n], fed[0][at:at + n], delay)
            at += n
        if not states:
            return gate_in.new_zeros((0, hid)), gate_in.new_zeros(0)
        return torch.cat(states), torch.cat(values)

def mape(pred: torch.Tensor, label: torch.Tensor, mask: torch.Tensor) -> torch.Tensor:
    """Mean absolute percentage error over the known labels (as a fraction)."""
    y = label[mask]
    return ((pred[mask] - y).abs() / y.clamp(min=1e-6)).mean()


__all__ = ["DELAY_SCALE", "TIME_SCALE", "EtaModel", "mape"]
