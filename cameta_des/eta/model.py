"""The multi-agent ETA model (paper, "Model architecture"), encode-process-decode.

Shapes (F floor nodes, R robots, E eta edges, A association edges, H = 64):

- encoders: floor (F, 10) -> (F, H); robot (R, 3) -> (R, H); eta edge (E, 4) -> (E, H).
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

import torch
from torch import nn
from torch.nn import functional as F
from torch_geometric.nn import HEATConv

from .graph import EDGE_DIM, ROBOT_DIM, TIME_SCALE, Tensors

DELAY_SCALE = 10.0  # seconds of delay per model unit


def _mlp(i: int, o: int) -> nn.Sequential:
    return nn.Sequential(nn.Linear(i, o), nn.ReLU(), nn.Linear(o, o))


class EtaModel(nn.Module):
    """Predicts when every robot leaves every node of its route (and so its arrival)."""

    def __init__(self, floor_dim: int = 10, hidden: int = 64, heads: int = 3,
                 method: str = "dms") -> None:
        super().__init__()
        if method not in ("dms", "ims"):
            raise ValueError(f"method must be 'dms' or 'ims', not {method!r}")
        self.method = method
        self.hidden, self.heads, self.floor_dim = hidden, heads, floor_dim
        self.enc_floor = _mlp(floor_dim, hidden)
        self.enc_robot = _mlp(ROBOT_DIM, hidden)
        self.enc_eta = _mlp(EDGE_DIM, hidden)
        self.conv = HEATConv(hidden, hidden, num_node_types=2, num_edge_types=3,
                             edge_type_emb_dim=8, edge_dim=EDGE_DIM, edge_attr_emb_dim=16,
                             heads=heads, concat=True)
        wide = heads * hidden
        self.updater = nn.Linear(hidden + 2 * wide, hidden)
        self.h0 = nn.Linear(wide, hidden)
        self.cell = nn.GRUCell(hidden + 1, hidden)
        self.head = nn.Linear(hidden, 1)
        nn.init.constant_(self.head.bias, -3.0)  # about the mean delay: ~0.5 s a node

    def config(self) -> dict[str, object]:
        return {"floor_dim": self.floor_dim, "hidden": self.hidden, "heads": self.heads,
                "method": self.method}

    def embed(self, t: Tensors) -> tuple[torch.Tensor, torch.Tensor]:
        """Encode and pass messages once: (updated eta edges (E, H), robots (R, 3H))."""
        x = torch.cat([self.enc_floor(t.x_floor), self.enc_robot(t.x_robot)])
        n_assoc = int(t.edge_index.shape[1]) - 2 * int(t.eta_attr.shape[0])
        edge_attr = torch.cat([t.eta_attr.new_zeros((n_assoc, EDGE_DIM)), t.eta_attr,
                               t.eta_attr])
        h = F.elu(self.conv(x, t.edge_index, t.node_type, t.edge_type, edge_attr))
        robots = h[t.floors:]
        eta = self.enc_eta(t.eta_attr)
        upd = F.relu(self.updater(torch.cat([eta, robots[t.eta_robot], h[t.eta_node]], 1)))
        return upd, robots

    def forward(self, t: Tensors, teacher: bool | None = None) -> torch.Tensor:
        """Predicted leave time of every eta edge, seconds, (E,). ``teacher`` (default: IMS
        while training) feeds back actual delays where the labels know them."""
        upd, robots = self.embed(t)
        use_actual = (self.method == "ims" and self.training) if teacher is None else teacher
        n_robot, length = t.seq.shape
        h = torch.tanh(self.h0(robots))
        delay = upd.new_zeros(n_robot)  # accumulated predicted delay, model units
        fed = upd.new_zeros(n_robot)  # what is fed back
        out = upd.new_zeros(int(upd.shape[0]))
        actual = None
        if use_actual and t.label is not None and t.mask is not None:
            actual = ((t.label - t.eta_naive) / DELAY_SCALE).float()
        for k in range(length):
            idx = t.seq[:, k]
            active = idx >= 0
            e = idx.clamp(min=0)
            inp = torch.cat([upd[e], fed.unsqueeze(1)], dim=1)
            h_new = self.cell(inp, h)
            h = torch.where(active.unsqueeze(1), h_new, h)
            step = F.softplus(self.head(h_new).squeeze(1))
            delay = torch.where(active, delay + step, delay)
            out = out.index_put((idx[active],), delay[active])
            if actual is not None and t.mask is not None:
                known = active & t.mask[e]
                fed = torch.where(known, actual[e], delay)
                delay = torch.where(known, actual[e], delay)
            else:
                fed = delay
        return t.eta_naive + out.double() * DELAY_SCALE


def mape(pred: torch.Tensor, label: torch.Tensor, mask: torch.Tensor) -> torch.Tensor:
    """Mean absolute percentage error over the known labels (as a fraction)."""
    y = label[mask]
    return ((pred[mask] - y).abs() / y.clamp(min=1e-6)).mean()


__all__ = ["DELAY_SCALE", "TIME_SCALE", "EtaModel", "mape"]
