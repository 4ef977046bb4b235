"""What the ETA model's passes hand each other and the predictor keeps: each node's HEAT
terms, where a decoding takes robots up, and what a decoding went through."""

from __future__ import annotations

from dataclasses import dataclass

import torch


@dataclass(frozen=True)
class NodeTerms:
    """What HEAT computes of each node alone (N nodes, inference): its projection ``xp``
    (N, H), its attention terms as an edge's destination and as its source (N, heads), and
    the message it sends (N, H). Each row depends on that node's features only, so rows
    can be kept, gathered and joined as the nodes are."""

    xp: torch.Tensor
    att_dst: torch.Tensor
    att_src: torch.Tensor
    msg: torch.Tensor

    def tensors(self) -> tuple[torch.Tensor, ...]:
        return self.xp, self.att_dst, self.att_src, self.msg

    def part(self, lo: int, hi: int) -> NodeTerms:
        """Rows ``lo:hi`` (views)."""
        return NodeTerms(*(f[lo:hi] for f in self.tensors()))

    def rows(self, idx: torch.Tensor) -> NodeTerms:
        return NodeTerms(*(torch.index_select(f, 0, idx) for f in self.tensors()))

    @staticmethod
    def cat(parts: list[NodeTerms]) -> NodeTerms:
        return NodeTerms(*(torch.cat(col) for col in zip(*(p.tensors() for p in parts),
                                                          strict=True)))

    def put(self, idx: torch.Tensor, new: NodeTerms) -> None:
        """Rows ``idx`` replaced by ``new`` (in place)."""
        for mine, theirs in zip(self.tensors(), new.tensors(), strict=True):
            mine[idx] = theirs


@dataclass(frozen=True)
class Resume:
    """Where :meth:`EtaModel.decode` takes each robot up: its first step to decode (0: from
    the start), and its GRU state (R', H) and accumulated delay (R',) after the step before
    (read where ``begin`` > 0)."""

    begin: torch.Tensor
    state: torch.Tensor
    delay: torch.Tensor


@dataclass(frozen=True)
class Decoded:
    """What :meth:`EtaModel.decode` computed: ``out`` the predicted leave time of every eta
    edge (E,), seconds; ``edges`` the edges it decoded (E',), and after each of them the GRU
    state (E', H) and the accumulated delay (E',), in model units."""

    out: torch.Tensor
    edges: torch.Tensor
    state: torch.Tensor
    delay: torch.Tensor


__all__ = ["Decoded", "NodeTerms", "Resume"]
