# The MovingAI warehouse benchmark at cell level, as the MAPF comparisons run it: one robot
# per cell, 4-connected, the first 400 agents of the first random scenario file.
name: movingai-warehouse-cell
seed: 1
map:
  file: maps/warehouse-10-20-10-2-1.map
  connectivity: 4
tiles:
  size: 1
  capacity: 1
fleet:
  robots: 400
  speed_cells_s: 1.0
tasks:
  kind: one_shot
  scen: maps/warehouse-10-20-10-2-1-random-1.scen
  agents: 400
  deadline_s: 600
noise:
  forced_wait_prob: 0.001
planner:
  kind: astar
  # with `--planner cameta` (the shipped DMS trained at cell level, dms-cell.pt): the
  # congestion planner's route weighed among the candidates, and the planner choosing the
  # route of a robot rerouted round a deadlock (`--planner congestion` replans too); a
  # candidate costed by the fleet's summed arrivals, and a second of the predicted makespan
  # (the latest arrival) counted 50 times, the congestion route kept unless another is
  # predicted more than planner.sum_tolerance_s (0.1 s) better. These pay off at cell level,
  # here and on MovingAI warehouses not trained on; on this map the paper's cost
  # (`--set planner.cost=deadline --set planner.makespan_weight=0`) plans about as well, on
  # those it plans worse (docs/planner-payoff.md)
  congestion_route: true
  replan: true
  cost: sum
  makespan_weight: 50
