"""``cameta-des bench``: the standard measurements, reported as plain figures."""

from __future__ import annotations

import os
import platform
import resource
import sys
import tempfile
import time
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

from . import compiled
from . import records as R
from .errors import UserError
from .mcaplog import McapSink
from .paths import real
from .runner import RunResult, prepare, scenario_planner, simulate
from .scenario import Scenario, load_scenario, scenario_from_dict


def standard_scenario(robots: int = 1000, size: int = 100, seed: int = 1) -> dict[str, Any]:
    """The standard bench scenario: generated warehouse, tiles of 4, one-shot A*, noise 1e-3."""
    return {
        "name": f"bench-{size}x{size}-{robots}",
        "seed": seed,
        "map": {"generator": "warehouse", "width": size, "height": size},
        "tiles": {"size": 4, "capacity": {"cells_per_robot": 1}},
        "fleet": {"robots": robots, "speed_cells_s": 1.0},
        "tasks": {"kind": "one_shot"},
        "noise": {"forced_wait_prob": 1e-3},
        "planner": {"kind": "astar"},
    }


def dense_scenario(seed: int = 1) -> dict[str, Any]:
    """The dense bench scenario: 2,000 robots on a generated 128 x 128 warehouse at tiles of 4,
    one robot per free cell, noise 1e-3; traffic that blocks and deadlocks a lot."""
    data = standard_scenario(robots=2000, size=128, seed=seed)
    data["name"] = "bench-dense-128x128-2000"
    return data


def peak_rss_mb() -> float:
    kb = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
    return kb / 1024.0 if sys.platform != "darwin" else kb / 1024.0 / 1024.0


def machine() -> dict[str, Any]:
    """What ran a bench, reported beside its figures: the processor (as the OS names it) and
    its cores. The same code runs at another speed on another machine, and on a shared one
    from hour to hour."""
    cpu = platform.processor() or platform.machine()
    try:
        with open("/proc/cpuinfo", encoding="utf-8") as f:
            cpu = next(line.split(":", 1)[1].strip() for line in f
                       if line.startswith("model name"))
    except (OSError, StopIteration):
        pass
    return {"cpu": cpu, "cores": os.cpu_count() or 1}


def bench_sim(robots: int = 1000, size: int = 100, seed: int = 1,
              repeat: int = 5, dense: bool = True) -> dict[str, Any]:
    """Run the standard scenario with no sink but the summary; the simulation phase
    ``repeat`` times on the same plan (the best CPU time is the figure, as ``timeit`` does:
    the others measure the machine's noise; the median is reported beside it). ``dense``:
    the dense scenario too, as the ``dense`` block (the cost of a move under congestion)."""
    wall0 = time.perf_counter()
    scenario = scenario_from_dict(standard_scenario(robots, size, seed))
    out = _sim_figures(scenario, repeat)
    out["wall_s"] = round(time.perf_counter() - wall0, 3)
    out.update(robots=robots, map=f"{size}x{size}")
    if dense:
        wall0 = time.perf_counter()
        crowded = scenario_from_dict(dense_scenario(seed))
        figures = _sim_figures(crowded, max(1, repeat // 2))
        figures["wall_s"] = round(time.perf_counter() - wall0, 3)
        keep = ("scenario", "robots_total", "nodes", "arrived", "end_reason", "makespan_s",
                "transitions", "deadlocks", "conflicts", "sim_cpu_s", "transitions_per_s",
                "wall_s")
        out["dense"] = {k: figures[k] for k in keep}
        out["dense"]["robots"] = out["dense"].pop("robots_total")
    out["peak_rss_mb"] = round(peak_rss_mb(), 1)
    return out | {"engine": "compiled (mypyc)" if compiled() else "python", **machine()}


def _unstopped(result: RunResult) -> RunResult:
    """A run a signal stopped (the engine ends it ``stopped``) stops the bench too."""
    if result.reason == "stopped":
        raise KeyboardInterrupt
    return result


def _sim_figures(scenario: Scenario, repeat: int) -> dict[str, Any]:
    prep = prepare(scenario)
    result = _unstopped(simulate(scenario, prepared=prep))
    cpu = [result.sim_cpu_s]
    for _ in range(repeat - 1):
        again = _unstopped(simulate(scenario, prepared=prep))
        assert again.summary["transitions"] == result.summary["transitions"]
        cpu.append(again.sim_cpu_s)
    s = result.summary
    best, median = min(cpu), sorted(cpu)[len(cpu) // 2]
    return {
        "scenario": scenario.name,
        "robots_total": s["robots_total"],
        "nodes": prep.tiles.n_nodes,
        "arrived": s["arrived"],
        "end_reason": s["end_reason"],
        "makespan_s": s["makespan_s"],
        "transitions": s["transitions"],
        "deadlocks": s["deadlocks"],
        "conflicts": s["conflicts"],
        "events": s["events"],
        "plan_s": round(prep.plan_s, 3),
        "sim_cpu_s": round(best, 4),
        "sim_cpu_s_median": round(median, 4),
        "repeats": len(cpu),
        "transitions_per_s": round(s["transitions"] / max(best, 1e-9)),
        "transitions_per_s_median": round(s["transitions"] / max(median, 1e-9)),
    }


def _timed_run(scenario: Scenario, log: Path | None) -> tuple[float, float]:
    """Wall seconds of one whole run (prepare + simulate, and the log if ``log``), and the
    log's size in MB."""
    t0 = time.perf_counter()
    prep = prepare(scenario)
    sink = McapSink(log, scenario, prep.grid, prep.tiles) if log is not None else None
    result = simulate(scenario, [sink] if sink is not None else [], prepared=prep)
    if sink is not None:
        sink.finish(result.summary)
    wall = time.perf_counter() - t0
    return wall, (log.stat().st_size / 1e6 if log is not None else 0.0)


def bench_log(robots: int = 1000, size: int = 100, seed: int = 1, repeat: int = 3,
              scenario_file: Path | None = None) -> dict[str, Any]:
    """The standard scenario with and without its MCAP log, alternately ``repeat`` times
    (best of each); and the log size of ``scenario_file`` (e.g. warehouse-1000.yaml)."""
    scenario = scenario_from_dict(standard_scenario(robots, size, seed))
    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / "bench.mcap"
        plain, logged, mb = [], [], 0.0
        for _ in range(repeat):
            plain.append(_timed_run(scenario, None)[0])
            wall, mb = _timed_run(scenario, path)
            logged.append(wall)
        out: dict[str, Any] = {
            "scenario": scenario.name,
            "wall_s_no_log": round(min(plain), 3),
            "wall_s_log": round(min(logged), 3),
            "log_ratio": round(min(logged) / min(plain), 3),
            "log_mb": round(mb, 2),
        }
        if scenario_file is not None:
            other = load_scenario(scenario_file)
            wall, mb = _timed_run(other, Path(tmp) / "other.mcap")
            out.update({"other_scenario": other.name, "other_wall_s_log": round(wall, 3),
                        "other_log_mb": round(mb, 2)})
    return out | machine()


def bench_dashboard(robots: int = 1000, size: int = 100, seed: int = 1, seconds: float = 5.0,
                    speed: float = 16.0, seeks: int = 20,
                    scenario_file: Path | None = None) -> dict[str, Any]:
    """Frames per second of the dashboard (200 x 60, headless) while the engine runs the
    standard scenario live at ``speed``; and seek times in a replay of ``scenario_file``'s
    log (each seek on a freshly opened log: the worst case, nothing kept yet)."""
    import asyncio
    import random

    from .dashboard import LogSource, make_dashboard
    from .dashboard.mapview import MapView
    from .live import LiveSource

    scenario = scenario_from_dict(standard_scenario(robots, size, seed))
    source = LiveSource(scenario, prepare(scenario))
    app = make_dashboard(source, speed=speed)
    out: dict[str, Any] = {"scenario": scenario.name, "terminal": "200x60", "speed": speed}

    async def watch() -> None:
        async with app.run_test(size=(200, 60)) as pilot:
            await pilot.pause(0.5)
            view = app.query_one(MapView)
            f0, t0 = view.frames, time.perf_counter()
            await pilot.pause(seconds)
            out["fps"] = round((view.frames - f0) / (time.perf_counter() - t0), 1)
            out["sim_s_shown"] = round(app.clock, 1)
            t1 = time.perf_counter()
            for _ in range(20):
                view.redraw(app.state)
                view.lines()
            out["paint_ms"] = round((time.perf_counter() - t1) / 20 * 1000, 2)
            source.stop()

    asyncio.run(watch())
    source.wait(60)
    if scenario_file is not None:
        other = load_scenario(scenario_file)
        with tempfile.TemporaryDirectory() as tmp:
            path = Path(tmp) / "replay.mcap"
            _timed_run(other, path)
            t0 = time.perf_counter()
            LogSource(path)
            out["replay_open_s"] = round(time.perf_counter() - t0, 3)
            rng = random.Random(seed)
            end = LogSource(path).end_time()
            times = []
            for _ in range(seeks):
                src = LogSource(path)
                t0 = time.perf_counter()
                src.seek(rng.uniform(0.0, end))
                times.append(time.perf_counter() - t0)
            src = LogSource(path)
            warm = []
            for _ in range(seeks):
                t0 = time.perf_counter()
                src.seek(rng.uniform(0.0, end))
                warm.append(time.perf_counter() - t0)
            out.update({"replay_scenario": other.name, "seek_max_s": round(max(times), 3),
                        "seek_mean_s": round(sum(times) / len(times), 3),
                        "seek_warm_max_s": round(max(warm), 3)})
    return out | machine()


def bench_eta(robots: int = 1000, size: int = 100, seed: int = 1, repeat: int = 7,
              checkpoint: Path | None = None) -> dict[str, Any]:
    """ETA inference on the standard scenario's state at dispatch: every robot's ETA under one
    candidate route of robot 0 (k = 1) and under four (k = 4), through the planner's
    predictor (graph building included), median of ``repeat``."""
    import statistics

    import torch

    from .eta.checkpoint import load_model, shipped_models
    from .eta.graph import StaticLayer
    from .eta.model import EtaModel
    from .eta.predict import EtaPredictor

    scenario = scenario_from_dict(standard_scenario(robots, size, seed))
    prep = prepare(scenario)
    paths = [checkpoint] if checkpoint is not None else shipped_models()[:1]
    model = load_model(paths[0]) if paths else EtaModel().eval()
    predictor = EtaPredictor(model, StaticLayer.of(prep.tiles))
    routes = list(prep.routes)
    prio = [-r.cost for r in routes]
    # four candidates for robot 0: its shortest route and detours around tiles of it
    cands = [routes[0]]
    router = prep.router
    cells = routes[0].cells
    for k in range(1, 4):
        avoid = set(cells[len(cells) * k // 4: len(cells) * k // 4 + 3]) - {cells[0], cells[-1]}
        path = router.path_avoiding(cells[0], cells[-1], avoid)
        cands.append(router.route(path, prep.tiles) if path is not None else routes[0])
    work: tuple[tuple[int, ...], tuple[int, ...]] = ((), ())

    def run(k: int) -> float:
        nonlocal work
        t0 = time.perf_counter()
        got = predictor.predict(routes[1:], prio[1:], cands[:k], prio[0])
        work = got.decoded, got.decoded_edges
        return (time.perf_counter() - t0) * 1000

    run(4)
    k1 = statistics.median(run(1) for _ in range(repeat))
    k4 = statistics.median(run(4) for _ in range(repeat))
    return {"robots": robots, "eta_edges": sum(len(r.nodes) for r in routes),
            "floor_nodes": prep.tiles.features.shape[0], "k1_ms": round(k1, 1),
            "k4_ms": round(k4, 1), "k4_robots_decoded": list(work[0]),
            "k4_edges_decoded": list(work[1]),
            "threads": torch.get_num_threads(),
            "model": str(paths[0]) if paths else "untrained", **machine()}


class _Dispatches:
    """Counts a run's decisions for a progress display: ``report(label, done, total)``."""

    kinds: frozenset[type[R.Record]] | None = frozenset({R.Decision})

    def __init__(self, report: Callable[[str, int, int], None], label: str, total: int) -> None:
        self.report, self.label, self.total = report, label, total
        self.done = 0

    def emit(self, record: R.Record) -> None:
        self.done += 1
        self.report(self.label, self.done, self.total)

    def close(self) -> None:
        pass


def bench_planner(scenarios: Sequence[Path | None] = (), kind: str = "cameta",
                  checkpoint: Path | None = None, repeat: int = 3,
                  progress: Callable[[str, int, int], None] | None = None) -> dict[str, Any]:
    """Dispatch every robot of one-shot runs with planner ``kind`` (no simulation: the
    planning at the start): total seconds per fleet and the per-dispatch latency. The
    ``scenarios`` (default: 500 and 1000 robots of the standard scenario) run as given, each
    planned ``repeat`` times from the same start: the median is the figure (as in ``bench
    eta``), every run beside it (this machine's speed drifts by 10-20 % within an hour), and
    whether every run made the same choices; for the MAPF planners, also the plan's sum of
    costs against its lower bound (every robot on its shortest path, as if alone), and
    whether the plan takes every robot to its goal.
    ``progress(label, done, total)``: after each dispatch."""
    import statistics

    from .engine import World
    from .sinks import ListSink, Sink, Stream
    from .summary import latency_figures

    over = [f"planner.kind={kind}"]
    if checkpoint is not None:
        over.append(f"planner.checkpoint={real(checkpoint)}")
    files = [f for f in scenarios if f is not None]
    runs = ([load_scenario(f, over) for f in files] if files
            else [scenario_from_dict(standard_scenario(n), overrides=over) for n in (500, 1000)])
    for f, sc in zip(files, runs, strict=False):
        if sc.tasks.kind != "one_shot":  # (lifelong legs are dispatched as the run goes)
            raise UserError(f"--scenario {f}: expected a one-shot scenario (the planning at "
                            f"the start is what is timed), got tasks.kind {sc.tasks.kind}")
    out: dict[str, Any] = {"planner": kind, "repeat": repeat}
    latency: list[float] = []
    for sc in runs:
        prep = prepare(sc)
        seconds: list[float] = []
        choices: list[list[int]] = []
        ms: list[float] = []
        for i in range(repeat):
            planner = scenario_planner(sc, prep)
            sink = ListSink([R.Decision, R.JointPlan, R.PlanFallback])
            sinks: list[Sink] = [sink]
            if progress is not None:
                sinks.append(_Dispatches(progress, f"{sc.name}, run {i + 1} of {repeat}",
                                         len(prep.routes)))
            world = World(sc, prep.grid, prep.tiles, prep.router, prep.starts, prep.goals,
                          Stream(sinks), planner)
            world.place()
            t0 = time.perf_counter()
            world.dispatch_one_shot(prep.routes, prep.deadlines)
            seconds.append(time.perf_counter() - t0)
            decisions = [r for r in sink.records if isinstance(r, R.Decision)]
            choices.append([r.chosen for r in decisions])
            ms += [r.latency_ms for r in decisions]
        n = len(prep.routes)
        joint = [r for r in sink.records if isinstance(r, R.JointPlan)]
        if joint:  # (of the last run: every run makes the same plan)
            lower = sum(r.cost for r in prep.routes) / sc.fleet.speed_cells_s
            out[f"plan_sum_of_costs_s_{n}"] = round(joint[-1].sum_of_costs_s, 1)
            out[f"lower_bound_s_{n}"] = round(lower, 1)
            out[f"over_lower_bound_pct_{n}"] = round(100 * (joint[-1].sum_of_costs_s / lower
                                                            - 1), 1)
            # every robot ends on its goal in the plan (one-shot PIBT may stall short of it)
            out[f"plan_reaches_every_goal_{n}"] = not any(
                isinstance(r, R.PlanFallback) for r in sink.records)
        out[f"plan_s_{n}"] = round(statistics.median(seconds), 2)
        out[f"plan_s_{n}_runs"] = [round(t, 2) for t in seconds]
        out[f"same_choices_{n}"] = all(c == choices[0] for c in choices)
        latency += ms
        mine = latency_figures(ms)
        out[f"dispatch_p50_ms_{n}"], out[f"dispatch_p95_ms_{n}"] = mine["p50"], mine["p95"]
        out[f"scenario_{n}"] = sc.name
    every = latency_figures(latency)
    out["dispatch_p50_ms"], out["dispatch_p95_ms"] = every["p50"], every["p95"]
    return out | machine()


__all__ = [
    "bench_dashboard",
    "bench_eta",
    "bench_log",
    "bench_planner",
    "bench_sim",
    "dense_scenario",
    "machine",
    "peak_rss_mb",
    "standard_scenario",
]
