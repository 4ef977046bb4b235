# The paper's setting: a 100 x 100 m generated warehouse, 500 robots with random goals,
# one constant time constraint for every robot, A* routes, execution noise.
name: warehouse-500
seed: 1
map:
  generator: warehouse
  width: 100
  height: 100
  cell_size_m: 1.0
  bottlenecks: 2
  open_areas: 1
tiles:
  size: 4
  capacity: {cells_per_robot: 1}
fleet:
  robots: 500
  speed_cells_s: 1.0
tasks:
  kind: one_shot
  deadline_s: 400
noise:
  forced_wait_prob: 0.001
planner:
  kind: astar
