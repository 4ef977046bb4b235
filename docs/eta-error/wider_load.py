"""Does the model lack the queue that forms at a node? An experiment, not the shipped model: a
sixth eta-edge feature, the load over a wider window (the robots that plan to be in the node
within ``W`` seconds of this robot's naive stay, per free cell; ``W`` = 0 is the load feature
itself, a huge ``W`` every robot that crosses the node at any time). It trains DMS on a dataset
with the recipe of the width test in ``docs/eta-error/experiments.md`` (6 epochs, 3 of them the
Huber warm-up, no route load) and prints the evaluation table on the 20 held-out maps.

Run from the repository root (about 13 minutes on this machine)::

    cameta-des dataset --out data/eta300 --maps 300 --robots 250,500,1000 --seed 1
    python docs/eta-error/wider_load.py data/eta300 30 out/wide30.pt
"""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np
import numpy.typing as npt
from recipe import add_edge_features, train_and_report

import cameta_des.eta.graph as G


def wider_load(graph: G.EtaGraph, w: float) -> npt.NDArray[np.float32]:
    idx = np.arange(len(graph.eta_node))
    if len(idx) == 0:
        return np.zeros(0, dtype=np.float32)
    start, end = G._stays(graph, idx)
    node = graph.eta_node
    bounds = G._Axis.bounds(start - w, end + w)
    stays = G._Axis(node, start, end, *bounds)
    wide = G._Axis(node, start - w, end + w, *bounds)
    return G._per_cell(graph, node, G._overlapping(stays, wide) - 1, G.TILE_CELLS)


def main() -> None:
    data, w, out = Path(sys.argv[1]), float(sys.argv[2]), Path(sys.argv[3])
    add_edge_features(lambda graph: wider_load(graph, w)[:, None], 1)
    train_and_report(data, out)


if __name__ == "__main__":
    main()
