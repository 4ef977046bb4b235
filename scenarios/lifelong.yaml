# Lifelong operation: a Poisson stream of pick/drop tasks between the map's stations,
# each task to the nearest idle robot, with a deadline per task.
name: lifelong
seed: 3
map:
  generator: warehouse
  width: 64
  height: 40
  stations: 10
tiles:
  size: 4
  capacity: {cells_per_robot: 1}
fleet:
  robots: 40
tasks:
  kind: lifelong
  rate_per_s: 0.25
  duration_s: 600
  deadline_s: 200
  service_s: 2
  stations: map
noise:
  forced_wait_prob: 0.001
