"""The floor as a network of queues (C: network.c)."""

def leave_many(m: int, threads: int, spec: int) -> None:
    """Every stay's leave time and wait of ``m`` networks, on up to ``threads`` threads;
    ``spec``: the address of an (m, 13) int64 array, a network a row: its stays, robots and
    floor nodes, the addresses of its buffers, the features' width and the columns it
    writes (see network.c)."""

def replay_many(m: int, threads: int, spec: int, patience: float) -> None:
    """The floor replayed by the engine's rules (queueing.replay_leave) for ``m`` fleets, on
    up to ``threads`` threads; ``spec``: the address of an (m, 13) int64 array, a fleet a
    row (see network.c); ``patience``: seconds before a robot on a knot is pushed through."""

def detour_many(m: int, threads: int, spec: int, step_s: float, patience: float) -> None:
    """The floor replayed with the local planner's ways round (eta/detour.py) for ``m``
    fleets, on up to ``threads`` threads; ``spec``: the address of an (m, 13) int64 array, a
    fleet a row (see network.c); ``step_s``: seconds a step of a way round takes;
    ``patience``: seconds before a robot on a knot is pushed through."""
