from array import array

def earliest(indptr: array[int], indices: array[int], dist: array[int], occ: array[int],
             parked: array[int], seen: array[int], came: array[int], out: array[int], n: int,
             steps: int, start: int, goal: int, bound: int, sid: int,
             max_expanded: int) -> int: ...
