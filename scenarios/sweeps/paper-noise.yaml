# The paper's planner experiment (CAMETA, IROS 2023, "planners under noise"): 500 robots on one
# generated evaluation map with open areas, corridors and bottlenecks; the same starts and goals
# for every planner and seed (the seed changes only the noise); one constant time constraint;
# forced-wait probability {0, 1e-7, 1e-6, 1e-5, 1e-4} as in the paper, plus 1e-3 and 1e-2.
#   cameta-des sweep scenarios/sweeps/paper-noise.yaml          # results/paper-noise
name: paper-noise
base: ../warehouse-500.yaml
set:
  map.seed: 2026          # one evaluation map (not one the shipped model was trained on)
  tasks.seed: 2026        # the same tasks for every planner and seed
  tasks.deadline_s: 180   # tight enough that naive routes make some robots late
grid:
  planner:                # named override sets: pibt and lacam are MAPF: at cell level
    astar: {planner.kind: astar}
    pibt: {planner.kind: pibt, tiles.size: 1, tiles.capacity: 1}
    lacam: {planner.kind: lacam, tiles.size: 1, tiles.capacity: 1}
    congestion: {planner.kind: congestion}
    cameta: {planner.kind: cameta}   # lateness within 0.5 s of the least counts as equal
    cameta-exact: {planner.kind: cameta, planner.lateness_tolerance_s: 0}  # the paper's rule
  noise.forced_wait_prob: [0, 1.0e-7, 1.0e-6, 1.0e-5, 1.0e-4, 1.0e-3, 1.0e-2]
seeds: 20
metrics: [makespan_s, sum_of_costs_s, deadline_misses, arrived, conflicts, deadlocks, gridlock,
          end_reason, dispatch_ms.p50, dispatch_ms.p95]
keep_logs: false
