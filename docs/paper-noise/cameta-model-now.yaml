# The cameta rows of scenarios/sweeps/paper-noise.yaml alone, with the dms.pt that ships (run with
# the one of 2026-12-16 and again with that of 2026-12-21): cameta-des sweep
# docs/paper-noise/cameta-model-now.yaml --out DIR
name: paper-noise-cameta-now
base: ../../scenarios/warehouse-500.yaml
set:
  map.seed: 2026
  tasks.seed: 2026
  tasks.deadline_s: 180
grid:
  planner:
    cameta: {planner.kind: cameta}
  noise.forced_wait_prob: [0, 1.0e-7, 1.0e-6, 1.0e-5, 1.0e-4, 1.0e-3, 1.0e-2]
seeds: 20
metrics: [makespan_s, sum_of_costs_s, deadline_misses, arrived, conflicts, deadlocks, gridlock,
          end_reason, dispatch_ms.p50, dispatch_ms.p95]
keep_logs: false
