"""The Lab: the ETA model's data made by running the simulator (datasets, held-out
evaluation samples). It may call the runner; the model package (``cameta_des.eta``) may not."""
