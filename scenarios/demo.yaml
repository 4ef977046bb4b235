# A small warehouse that runs in a second: start here.
name: demo
seed: 7
map:
  generator: warehouse
  width: 48
  height: 32
  bottlenecks: 1
  open_areas: 1
  stations: 6
tiles:
  size: 4
  capacity: {cells_per_robot: 1}
fleet:
  robots: 60
  speed_cells_s: 1.0
tasks:
  kind: one_shot
  deadline_slack: 2.0
noise:
  forced_wait_prob: 0.001
planner:
  kind: astar
