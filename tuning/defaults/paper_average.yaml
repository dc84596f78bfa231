# The paper's average-task MTBO parameters (Table 1): one θ for every drone.
# m segments, T s horizon, delta_opt s compute budget.
params:
  m: 3
  T: 1.058
  delta_opt: 0.125
