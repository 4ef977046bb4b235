# A MovingAI benchmark instance at cell level (MAPF-like): one robot per cell,
# octile moves without corner cutting, the first 200 start/goal pairs of the .scen file.
name: movingai-warehouse
seed: 1
map:
  file: maps/warehouse-10-20-10-2-1.map
  connectivity: 8
tiles:
  size: 1
  capacity: 1
tasks:
  kind: one_shot
  scen: maps/warehouse-10-20-10-2-1-random-1.scen
  agents: 200
noise:
  forced_wait_prob: 0.001
