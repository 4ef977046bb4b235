"""Plans of the whole fleet for a jam: PIBT on the floor nodes, executed in the plan's order.

Every run goes through the run checker (capacity, adjacency, hold-before-leave, accounting).
"""

from __future__ import annotations

import random
from collections import deque
from itertools import pairwise

import pytest
from helpers import MAP_DIR, run_checked

from cameta_des import records as R
from cameta_des.engine import pibt
from cameta_des.scenario import scenario_from_dict


def _grid(w: int, h: int, walls: set[tuple[int, int]]) -> tuple[list[list[int]], dict]:
    ids = {(x, y): k for k, (x, y) in enumerate(
        (x, y) for y in range(h) for x in range(w) if (x, y) not in walls)}
    nbrs = [[] for _ in ids]
    for (x, y), k in ids.items():
        for d in ((1, 0), (-1, 0), (0, 1), (0, -1)):
            m = ids.get((x + d[0], y + d[1]))
            if m is not None:
                nbrs[k].append(m)
    return nbrs, ids


def _instance(seed: int, n: int = 60) -> tuple[list[list[int]], list[int], list[int], list[int]]:
    """A 12 x 10 grid with four walls broken at mid-height, capacities of one or two, ``n``
    robots placed within them and goals anywhere: (neighbours, capacity, starts, goals)."""
    rng = random.Random(seed)
    walls = {(x, y) for x in range(1, 11, 3) for y in range(1, 9) if y != 4}
    nbrs, _ = _grid(12, 10, walls)
    cap = [rng.choice((1, 1, 1, 2)) for _ in nbrs]
    starts, room = [], list(cap)
    for v in rng.sample(range(len(nbrs)), len(nbrs)):
        if len(starts) < n and room[v] > 0:
            room[v] -= 1
            starts.append(v)
    goals = [rng.randrange(len(nbrs)) for _ in starts]
    return nbrs, cap, starts, goals


def _execute(plan: pibt.Plan, goals: list[int], cap: list[int], rng: random.Random) -> bool:
    """Run the plan asynchronously, the moves in a random order among those allowed: a robot
    moves on (its waits skipped) when its next node is its turn in that node's order and has
    room; on its goal at the end of its path, it leaves. True if every move gets made."""
    order: dict[int, deque[int]] = {}
    for _, k, v in plan.moves:
        order.setdefault(v, deque()).append(k)
    ahead = [deque(v for a, v in pairwise(p) if v != a) for p in plan.paths]
    cur = [p[0] for p in plan.paths]
    load = [0] * len(cap)
    for k, v in enumerate(cur):
        if ahead[k] or v != goals[k]:
            load[v] += 1
    while any(ahead):
        ready = [k for k, nxt in enumerate(ahead) if nxt and order[nxt[0]][0] == k
                 and load[nxt[0]] < cap[nxt[0]]]
        if not ready:
            return False
        k = rng.choice(ready)
        v = ahead[k].popleft()
        order[v].popleft()
        load[cur[k]] -= 1
        cur[k] = v
        if ahead[k] or v != goals[k]:
            load[v] += 1
    return True


@pytest.mark.parametrize("seed", range(6))
def test_pibt_plans_within_capacity_and_its_entry_order_cannot_deadlock(seed: int) -> None:
    nbrs, cap, starts, goals = _instance(seed)
    plan = pibt.plan(starts, goals, nbrs, cap, seed=seed)
    paths = plan.paths
    assert all(p[0] == s for p, s in zip(paths, starts, strict=True))
    # an open floor: every robot gets there
    assert all(p[-1] == g for p, g in zip(paths, goals, strict=True))
    for t in range(max(len(p) for p in paths) - 1):
        after: dict[int, int] = {}
        for k, p in enumerate(paths):
            if t + 1 < len(p):
                assert p[t + 1] == p[t] or p[t + 1] in nbrs[p[t]], f"robot {k} jumps at step {t}"
                after[p[t + 1]] = after.get(p[t + 1], 0) + 1
        assert all(c <= cap[v] for v, c in after.items()), f"over capacity after step {t}"
    # executed in continuous time, in any order the plan's entry order allows: no deadlock
    for trial in range(20):
        assert _execute(plan, goals, cap, random.Random(trial)), f"deadlock in trial {trial}"


def test_the_oracle_finds_the_deadlocks_of_entries_in_step_and_robot_order() -> None:
    # the same plans with each step's moves in robot order instead of decision order
    stuck = 0
    for seed in range(3):
        nbrs, cap, starts, goals = _instance(seed)
        plan = pibt.plan(starts, goals, nbrs, cap, seed=seed)
        by_robot = pibt.Plan(plan.paths, sorted(plan.moves, key=lambda m: (m[0], m[1])))
        stuck += sum(not _execute(by_robot, goals, cap, random.Random(t)) for t in range(10))
    assert stuck > 0


def test_a_line_of_robots_is_pushed_on_at_once() -> None:
    # one corridor, the most urgent robot at the back of a line of 500 to be pushed on (a push
    # recurses once per robot: past Python's default limit)
    n = 560
    nbrs = [[m for m in (v - 1, v + 1) if 0 <= m < n] for v in range(n)]
    starts = list(range(500))
    goals = [59 + k for k in range(500)]  # (in line order: nobody has to pass anybody)
    plan = pibt.plan(starts, goals, nbrs, [1] * n)
    assert all(p[-1] == g for p, g in zip(plan.paths, goals, strict=True))
    assert max(len(p) for p in plan.paths) == 60  # the whole line moves every step
    assert _execute(plan, goals, [1] * n, random.Random(0))


def test_the_breadth_first_hops_are_the_graph_distances() -> None:
    nbrs, ids = _grid(5, 4, {(1, 1), (2, 1), (3, 1)})
    goal = ids[(2, 0)]
    (row,) = pibt.hops(nbrs, [goal])
    assert row[ids[(2, 2)]] == 6 and row[ids[(0, 3)]] == 5 and row[goal] == 0


@pytest.mark.parametrize(("noise", "lookahead"), [(0.0, 1), (0.05, 1), (0.0, 3)])
def test_a_fleet_at_one_robot_a_tile_is_planned_jointly_and_every_robot_arrives(
        noise: float, lookahead: int) -> None:
    # 500 robots on a MovingAI warehouse at tiles of 4 admitting one robot each (69 % of its
    # nodes): the local planner alone trickles (makespan 2,288 s); the fleet plan moves them
    # all, its order holds under forced waits and with nodes held ahead
    scenario = scenario_from_dict({
        "name": "dense", "seed": 2, "map": {"file": str(MAP_DIR / "warehouse-10-20-10-2-1.map")},
        "tiles": {"size": 4, "capacity": 1}, "fleet": {"robots": 500, "lookahead": lookahead},
        "noise": {"forced_wait_prob": noise}})
    result, records, report = run_checked(scenario)
    assert result.summary["end_reason"] == "done" and report.arrived == 500
    assert result.summary["makespan_s"] < 1_500
    world = result.world
    assert not world.order and not world.planned and not world.fleet_plan  # nothing left over
    plans: dict[float, set[int]] = {}
    for r in records:
        if isinstance(r, R.Reroute) and r.reason == "jam":
            plans.setdefault(r.t, set()).add(r.robot)
    assert plans and max(len(ids) for ids in plans.values()) >= 100
