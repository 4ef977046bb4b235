# (int32 buffers: arrays with the buffer protocol)
Buffer = object

def earliest(indptr: Buffer, indices: Buffer, dist: Buffer, occ: Buffer, parked: Buffer,
             seen: Buffer, came: Buffer, out: Buffer, n: int, steps: int, start: int,
             goal: int, bound: int, sid: int, max_expanded: int) -> int: ...
def scatter(indptr: Buffer, indices: Buffer, dist: Buffer, starts: Buffer, goals: Buffer,
            orders: Buffer, margin: int, seconds: float, out: Buffer, lengths: Buffer) -> int: ...
