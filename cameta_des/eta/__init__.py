"""The ETA model: the graph of a fleet's state, its features, the HEAT network, training,
checkpoints and the planner's predictions. It knows nothing of the simulator."""
