"""The C kernels' boundary (cameta_des/eta/kernels.py): every buffer a kernel reads is checked
at its call site, and a wrong one is a ValueError naming the kernel and the argument.

The kernels run on a hand-made floor (six nodes in a row, four robots) through their real
call sites; a faulty buffer is put in at the check itself, where the call site hands it
over with the dtype and shape it computed, so that each argument is tried alone."""

from __future__ import annotations

import ctypes
import dataclasses
import re
from collections.abc import Callable
from typing import Any

import numpy as np
import pytest
import torch

import cameta_des.eta.fused as M
import cameta_des.eta.queues as Q
import cameta_des.eta.tensors as TN
from cameta_des.eta import kernels
from cameta_des.eta.graph import EtaGraph, StaticLayer, build_graph
from cameta_des.eta.kernels import address
from cameta_des.eta.model import EtaModel
from cameta_des.eta.tensors import Tensors, to_tensors
from cameta_des.eta.terms import NodeTerms

FLOORS = 6


class Leg:
    """A hand-made route: floor nodes and the cells travelled in each."""

    def __init__(self, nodes: list[int], node_cost: list[float]) -> None:
        self.nodes, self.node_cost = nodes, node_cost


def _floor() -> EtaGraph:
    """Six floor nodes in a row (each associated with itself and its neighbours), four robots
    of routes 4, 3, 2 and 1 nodes long (so that the decoder's steps shrink), half the edges
    labelled (so that IMS feeds actual delays back)."""
    floor_x = np.zeros((FLOORS, 10), np.float32)
    floor_x[:, 0] = [1 / 16, 2 / 16, 1 / 16, 4 / 16, 1 / 16, 1.0]
    pairs = ([(v, v) for v in range(FLOORS)] + [(v, v + 1) for v in range(FLOORS - 1)]
             + [(v + 1, v) for v in range(FLOORS - 1)])
    static = StaticLayer(floor_x, np.array(pairs, np.int64).T.copy())
    legs = [Leg([0, 1, 2, 3], [1, 2, 2, 1]), Leg([5, 4, 3], [2, 1, 2]), Leg([2, 3], [1, 3]),
            Leg([4], [2])]
    g = build_graph(static, legs, [0.0, -1.0, 2.0, 0.5])
    return dataclasses.replace(g, eta_label=g.eta_naive + 1.0,
                               eta_mask=np.arange(len(g.eta_node)) % 2 == 0)


@pytest.fixture(scope="module")
def floor() -> tuple[EtaGraph, Tensors, EtaModel]:
    g = _floor()
    torch.manual_seed(0)
    return g, to_tensors([g]), EtaModel(method="ims", hidden=16, heads=2).eval()


def _calls(floor: tuple[EtaGraph, Tensors, EtaModel]) -> dict[str, Callable[[], Any]]:
    """Each kernel's real call site, by the name its checks give (``/``: another case)."""
    g, t, model = floor
    some = torch.tensor([0, 2, FLOORS, FLOORS + 2])  # floor nodes and robots

    def hop(rows: torch.Tensor | None) -> Callable[[], Any]:
        def run() -> Any:
            with torch.no_grad():
                return model.heat(t, model.node_terms(t), rows)
        return run

    def recur() -> Any:
        with torch.no_grad():
            out = model.decode(t, teacher=True)  # (IMS: actual and known handed over too)
        return out.out, out.state, out.delay

    return {"heat.hop": hop(None), "heat.hop/some": hop(some),
            "heat.into": lambda: t.edges_into(some, with_row=False)[:3],
            "gru.recur": recur,
            "network.leave_many": lambda: Q.eta_networks([g, g]),
            "network.replay_many": lambda: Q.eta_replays([g])}


# each kernel's buffers, in the order of its C signature
BUFFERS = {
    "heat.hop": ["crow", "order", "src", "dst", "att_dst", "att_src", "msg", "xp", "eta_attr",
                 "w_emb_t", "b_emb", "wa_emb", "a_type", "w_lin_emb_t", "b_lin", "out"],
    "heat.into": ["rows", "assoc_src", "assoc_order", "assoc_crow", "eta_node", "eta_robot",
                  "first", "crow", "order", "src"],
    "gru.recur": ["active", "edges", "robot", "node", "attr", "w_1t", "b_1", "w_2t", "b_2", "up",
                  "w_ih_t", "b_ih", "w_fed", "w_hh_t", "b_hh", "w_head", "state0", "delay0",
                  "actual", "known", "states", "delays"],
    "network.leave_many": ["node", "start", "dur", "first", "servers", "naive", "feats"],
    "network.replay_many": ["node", "start", "dur", "first", "servers", "key", "naive",
                            "feats"],
}
# the indices into other buffers (bounds checked), and the offsets (never falling, or
# never rising: the decoder's robots still on their route at each step)
BOUNDED = {"heat.hop": ["crow", "order", "src", "dst"],
           "heat.into": ["rows", "assoc_order", "assoc_crow", "eta_node", "first"],
           "gru.recur": ["active", "edges", "robot", "node"],
           "network.leave_many": ["node", "first"], "network.replay_many": ["node", "first"]}
ORDERED = {"heat.into": ["assoc_crow", "first"], "gru.recur": ["active"],
           "network.leave_many": ["first"], "network.replay_many": ["first"]}
KERNEL = {"heat.hop": (M, "fused_hop"), "heat.into": (TN, "fused_into"),
          "gru.recur": (M, "fused_recur"), "network.leave_many": (Q, "networks_in_c"),
          "network.replay_many": (Q, "replays_in_c")}
CASES = ["heat.hop", "heat.hop/some", "heat.into", "gru.recur", "network.leave_many",
         "network.replay_many"]


def _built(kernel: str) -> None:
    module, name = KERNEL[kernel]
    if getattr(module, name) is None:
        pytest.fail(f"{kernel.split('.')[0]}.c is not built: run `pip install -e .` again")


def _handed(kernel: str, args: tuple[Any, ...]) -> list[int]:
    """The buffer addresses in a call of ``kernel`` (0: none), the network's read from its
    spec (a row of 13 int64 a network)."""
    if kernel == "heat.hop":
        return list(args[8:])
    if kernel == "heat.into":
        return list(args[4:])
    if kernel == "gru.recur":
        return [*args[4:20], *args[21:27]]
    m, spec = args[0], args[2]
    rows = np.ctypeslib.as_array((ctypes.c_int64 * (13 * m)).from_address(spec)).reshape(m, 13)
    width = 7 if kernel == "network.leave_many" else 8
    return [spec, *rows[:, 3:3 + width].ravel().tolist()]


Check = tuple[str, str, Any, str, tuple[int | None, ...], Any, Any]


def _spy(monkeypatch: pytest.MonkeyPatch, tamper: Callable[[Check], Any] | None = None
         ) -> tuple[list[Check], list[int]]:
    """Records every check the call sites make, and the address each returned; ``tamper``:
    what a check is handed instead of the call site's buffer (None: the buffer)."""
    seen: list[Check] = []
    addresses: list[int] = []

    def spied(kernel: str, name: str, x: Any, dtype: Any, shape: tuple[int | None, ...],
              within: Any = None, order: Any = None) -> int:
        check: Check = (kernel, name, x, dtype, shape, within, order)
        seen.append(check)
        y = tamper(check) if tamper is not None else None
        addresses.append(kernels.address(kernel, name, x if y is None else y, dtype, shape,
                                         within, order))
        return addresses[-1]

    monkeypatch.setattr(M, "address", spied)
    monkeypatch.setattr(Q, "address", spied)
    monkeypatch.setattr(TN, "address", spied)
    return seen, addresses


def _checks(kernel: str, run: Callable[[], Any], monkeypatch: pytest.MonkeyPatch
            ) -> list[Check]:
    """The checks of ``kernel``'s buffers that ``run`` makes (once each name)."""
    seen, _ = _spy(monkeypatch)
    run()
    return list({c[1]: c for c in seen if c[0] == kernel}.values())


@pytest.mark.parametrize("case", CASES)
def test_every_buffer_a_kernel_reads_is_checked(case: str, floor: Any,
                                                monkeypatch: pytest.MonkeyPatch) -> None:
    """What each kernel is handed are the addresses its checks returned, every one of its
    buffers (``dst`` none where row i is node i; a batch of networks, each network's)."""
    kernel = case.split("/")[0]
    _built(kernel)
    module, attr = KERNEL[kernel]
    real, handed = getattr(module, attr), []

    def watched(*args: Any) -> Any:
        handed.append(_handed(kernel, args))
        return real(*args)

    monkeypatch.setattr(module, attr, watched)
    seen, addresses = _spy(monkeypatch)
    _calls(floor)[case]()
    assert len(handed) == 1
    checked = [(c[1], at) for c, at in zip(seen, addresses, strict=True) if c[0] == kernel]
    expected = BUFFERS[kernel]
    if case == "heat.hop":
        expected = [n for n in expected if n != "dst"]
        assert handed[0][3] == 0  # (dst: none)
    if kernel == "network.leave_many":
        expected = expected * 6  # two graphs, three networks each
    assert [n for n, _ in checked if n != "spec"] == expected
    assert sorted(a for a in handed[0] if a) == sorted(at for _, at in checked)


def _wrong_dtype(x: Any) -> Any:
    if isinstance(x, torch.Tensor):
        return x.to(torch.float64 if x.dtype == torch.float32 else torch.float32)
    return x.astype(np.float64 if x.dtype == np.float32 else np.float32)


def _strided(x: Any) -> Any:
    """``x``'s values, every other element of a buffer twice as long in a dimension."""
    d = next(i for i, n in enumerate(x.shape) if n > 1)
    wide = (*x.shape[:d], 2 * x.shape[d], *x.shape[d + 1:])
    pick = (slice(None),) * d + (slice(None, None, 2),)
    if isinstance(x, torch.Tensor):
        y = x.new_empty(wide)[pick]
        y.copy_(x)
    else:
        y = np.empty(wide, x.dtype)[pick]
        y[...] = x
    return y


def _short(x: Any, shape: tuple[int | None, ...]) -> Any:
    """``x`` a row short in the first dimension the kernel reads at a set size (or with a
    dimension more where it sets none)."""
    d = next((i for i, n in enumerate(shape) if n is not None and n > 0), None)
    if d is None:
        return x[None]
    return x[(slice(None),) * d + (slice(0, x.shape[d] - 1),)]


FAULTS: dict[str, tuple[Callable[[Check], Any], Callable[[Check], str]]] = {
    "dtype": (lambda c: _wrong_dtype(c[2]), lambda c: f"expected dtype {c[3]}, found "),
    "layout": (lambda c: _strided(c[2]),
               lambda c: "expected a C-contiguous buffer, found strides ("),
    "shape": (lambda c: _short(c[2], c[4]), lambda c: "expected shape ("),
}


def _refused(kernel: str, name: str, run: Callable[[], Any], make: Callable[[Check], Any],
             monkeypatch: pytest.MonkeyPatch) -> tuple[Check, str]:
    """The check of ``name`` and the error of ``run`` where that check is handed
    ``make(check)`` instead of the call site's buffer."""
    def tamper(c: Check) -> Any:
        return make(c) if c[0] == kernel and c[1] == name else None

    seen, _ = _spy(monkeypatch, tamper)
    with pytest.raises(ValueError) as err:
        run()
    check = seen[-1]
    assert check[:2] == (kernel, name)  # (the error came from this check)
    return check, str(err.value)


@pytest.mark.parametrize("case", CASES)
def test_a_buffer_of_the_wrong_dtype_layout_or_shape_is_refused(
        case: str, floor: Any, monkeypatch: pytest.MonkeyPatch) -> None:
    """Each buffer in turn, of another dtype, strided, or a row short (what C would read
    as garbage, out of order, or past its end): a ValueError naming the kernel and the
    argument, what was expected and what was found; the kernel is not called."""
    kernel = case.split("/")[0]
    _built(kernel)
    run = _calls(floor)[case]
    checks = _checks(kernel, run, monkeypatch)
    _never_run(kernel, monkeypatch)
    for check in checks:
        for fault, (make, says) in FAULTS.items():
            mine, message = _refused(kernel, check[1], run, make, monkeypatch)
            assert message.startswith(f"{kernel}: {check[1]}: {says(mine)}"), (fault, message)


def _never_run(kernel: str, monkeypatch: pytest.MonkeyPatch) -> None:
    """``kernel`` replaced by a call that fails the test (a refused call must not reach C)."""
    module, attr = KERNEL[kernel]

    def never(*args: Any) -> None:
        raise AssertionError(f"{kernel} ran")

    monkeypatch.setattr(module, attr, never)


def _past(c: Check) -> Any:
    """The buffer of check ``c`` with a value just past its bounds."""
    y = c[2].clone() if isinstance(c[2], torch.Tensor) else c[2].copy()
    y[len(y) // 2] = c[5][1]
    return y


def _turned(c: Check) -> Any:
    """The buffer of check ``c`` reversed (still in bounds, no longer in order)."""
    if isinstance(c[2], torch.Tensor):
        return c[2].flip(0)
    return np.ascontiguousarray(c[2][::-1])


@pytest.mark.parametrize("case", CASES)
def test_an_index_out_of_bounds_or_offsets_out_of_order_are_refused(
        case: str, floor: Any, monkeypatch: pytest.MonkeyPatch) -> None:
    """Where a buffer's values index another one, a value past its end (C would read or
    write out of bounds); where they are offsets, a fall (a negative count): refused, the
    kernel not called."""
    kernel = case.split("/")[0]
    _built(kernel)
    run = _calls(floor)[case]
    checks = _checks(kernel, run, monkeypatch)
    _never_run(kernel, monkeypatch)
    bounded = [c for c in checks if c[5] is not None]
    ordered = [c[1] for c in checks if c[6] is not None]
    assert [c[1] for c in bounded] == [n for n in BOUNDED[kernel] if n != "dst" or
                                       case != "heat.hop"]
    assert ordered == ORDERED.get(kernel, [])
    for check in bounded:
        lo, hi = check[5]
        _, message = _refused(kernel, check[1], run, _past, monkeypatch)
        assert message.startswith(f"{kernel}: {check[1]}: expected values in [{lo}, {hi}), "
                                  "found values from "), message
        assert message.endswith(f" to {hi}"), message
    for check in (c for c in checks if c[6] is not None):
        never_ = "fall" if check[6] == "rising" else "rise"
        _, message = _refused(kernel, check[1], run, _turned, monkeypatch)
        assert message.startswith(f"{kernel}: {check[1]}: expected values that never "
                                  f"{never_}, found "), message


def _bare(kernel: str, name: str, x: Any, *args: Any, **kwargs: Any) -> int:
    """The address alone, as the call sites took it before they checked."""
    return x.data_ptr() if isinstance(x, torch.Tensor) else int(x.ctypes.data)


def _same(a: Any, b: Any) -> bool:
    if isinstance(a, torch.Tensor):
        return torch.equal(a, b)
    if isinstance(a, np.ndarray):
        return np.array_equal(a, b)
    return len(a) == len(b) and all(_same(x, y) for x, y in zip(a, b, strict=True))


def _close(a: Any, b: Any) -> bool:
    if isinstance(a, torch.Tensor):
        return torch.allclose(a, b, atol=1e-5, rtol=1e-5)
    if isinstance(a, np.ndarray):
        return np.array_equal(a, b)
    return len(a) == len(b) and all(_close(x, y) for x, y in zip(a, b, strict=True))


@pytest.mark.parametrize("case", CASES)
def test_a_checked_call_gives_what_the_unchecked_one_gave(
        case: str, floor: Any, monkeypatch: pytest.MonkeyPatch) -> None:
    """The checks change nothing a correct call computes: the same values, bit for bit, as
    with the bare addresses, and the fallback's (PyTorch operations, queueing.py)."""
    kernel = case.split("/")[0]
    _built(kernel)
    run = _calls(floor)[case]
    checked = run()
    monkeypatch.setattr(M, "address", _bare)
    monkeypatch.setattr(Q, "address", _bare)
    monkeypatch.setattr(TN, "address", _bare)
    assert _same(run(), checked)
    monkeypatch.setattr(*KERNEL[kernel], None)
    assert _close(run(), checked)


def test_inconsistent_inputs_from_the_call_paths_are_refused(floor: Any) -> None:
    """What the call sites are handed, not a buffer put in by hand: node terms a row short,
    or of fewer nodes than the graph; a node asked twice or past the last; a decoder's step
    of more robots than it has states; a tile graph's capacities of another floor; a
    network's feature column past its features. Each is refused where C would read or write
    past a buffer."""
    g, t, model = floor
    _built("heat.hop")
    _built("network.replay_many")
    n = t.floors + t.robots
    with torch.no_grad():
        terms = model.node_terms(t)
        short = NodeTerms(terms.xp, terms.att_dst, terms.att_src, terms.msg[:-1])
        with pytest.raises(ValueError, match=re.escape(
                f"heat.hop: msg: expected shape ({n}, 16), found ({n - 1}, 16)")):
            model.heat(t, short)
        with pytest.raises(ValueError, match=re.escape(
                f"heat.hop: crow: expected at most {n} entries (row i is node i, of {n - 1}), "
                f"found {n + 1}")):
            model.heat(t, terms.part(0, n - 1))
        with pytest.raises(ValueError, match=re.escape(
                "heat.into: rows: expected each node once, found node 2 twice")):
            model.heat(t, terms, torch.tensor([0, 2, 2, FLOORS]))
        with pytest.raises(ValueError, match=re.escape(
                f"heat.into: rows: expected values in [0, {n}), found values from 0 to {n}")):
            t.edges_into(torch.tensor([0, n]), with_row=False)
        h = model.nodes(t)
        steps = t.seq.T
        edges = steps[steps >= 0]  # step-major: the robots come longest first
        state, delay = torch.zeros(t.robots, 16), torch.zeros(t.robots)
        active = [4, 3, 2, 1]
        assert len(edges) == sum(active)
        up = model.updater_parts(h, t.floors)

        def recur(edges: torch.Tensor, state: torch.Tensor, delay: torch.Tensor) -> Any:
            return M.recur(model.cell, model.head, model.edge_layers(), up, t, edges, state,
                           delay, active, None, 1)

        recur(edges, state, delay)
        with pytest.raises(ValueError, match=re.escape(
                "gru.recur: active: expected values in [0, 4), found values from 1 to 4")):
            recur(edges, state[:3], delay[:3])
        with pytest.raises(ValueError, match=re.escape(
                "gru.recur: edges: expected shape (10,), found (9,)")):
            recur(edges[:-1], state, delay)
    other = dataclasses.replace(g, capacity=np.ones(FLOORS - 1, np.int64))
    with pytest.raises(ValueError, match=re.escape(
            f"network.replay_many: servers: expected shape ({FLOORS},), found ({FLOORS - 1},)")):
        Q.eta_replays([g, other])
    node, start, dur, first = Q._fleet_stays(g)
    out = np.zeros((len(node), 4), np.float32)
    servers = np.ones(FLOORS, np.int64)
    naive = g.eta_naive.astype(np.float64)
    Q._networks([Q._Network(node, start, dur, first, servers, naive, out, 3, -1)], 1)
    with pytest.raises(ValueError, match=re.escape(
            "network.leave_many: col: expected a column of feats, in [0, 4), found 4")):
        Q._networks([Q._Network(node, start, dur, first, servers, naive, out, 4, -1)], 1)
    with pytest.raises(ValueError, match=re.escape(
            "network.leave_many: wait_col: expected -1 or a column of feats, in [0, 4), found -2")):
        Q._networks([Q._Network(node, start, dur, first, servers, naive, out, 0, -2)], 1)


def test_the_check_itself() -> None:
    """:func:`address`: the address of a buffer that passes (a tensor's, an array's; any
    size where the shape says None), and what a refusal says: a tensor off the CPU, an
    array of the other byte order, an empty index array (nothing to bound)."""
    x = torch.arange(12, dtype=torch.int64).view(3, 4)
    assert address("k", "x", x, "int64", (3, None)) == x.data_ptr()
    a = np.zeros((3, 4), np.float32)
    assert address("k", "a", a, "float32", (None, 4)) == a.ctypes.data
    e = torch.zeros(0, dtype=torch.int64)
    assert address("k", "e", e, "int64", (0,), within=(0, 0), order="rising") == e.data_ptr()
    with pytest.raises(ValueError, match=re.escape(
            "k: x: expected shape (any, 5), found (3, 4)")):
        address("k", "x", x, "int64", (None, 5))
    with pytest.raises(ValueError, match=re.escape("k: x: expected shape (12,), found (3, 4)")):
        address("k", "x", x, "int64", (12,))
    with pytest.raises(ValueError, match=re.escape(
            "k: x: expected a C-contiguous buffer, found strides (1, 4)")):
        address("k", "x", x.T, "int64", (4, 3))
    with pytest.raises(ValueError, match=re.escape(
            "k: a: expected a C-contiguous buffer, found strides (1, 4)")):
        address("k", "a", a.T, "float32", (4, 3))
    with pytest.raises(ValueError, match=re.escape(
            "k: m: expected a tensor on the CPU, found one on meta")):
        address("k", "m", torch.empty(3, device="meta"), "float32", (3,))
    with pytest.raises(ValueError, match=re.escape("k: b: expected dtype int64, found >i8")):
        address("k", "b", np.arange(3, dtype=">i8"), "int64", (3,))
    with pytest.raises(ValueError, match=re.escape("k: f: expected dtype bool, found uint8")):
        address("k", "f", torch.zeros(3, dtype=torch.uint8), "bool", (3,))
    with pytest.raises(ValueError, match=re.escape(
            "k: o: expected values that never fall, found 5 then 4 at 2")):
        address("k", "o", np.array([0, 5, 4, 9]), "int64", (4,), within=(0, 10), order="rising")
