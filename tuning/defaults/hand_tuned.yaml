# Hand-tuned baseline: one θ for every drone (mjswarm.params.DEFAULT_PARAMS).
# The numbers live in mjswarm/params.py; tests/test_evaluate.py checks that this file equals them.
params:
  m: 4
  T: 1.5
  delta_opt: 0.1
