# average MTBO: recommendation of study 'average' (paper scale)
params:
  m: 7
  T: 1.5108693654883514
  delta_opt: 0.01
