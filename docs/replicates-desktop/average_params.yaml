# average MTBO: recommendation of study 'average' (reduced scale)
params:
  m: 6
  T: 0.9992865878371773
  delta_opt: 0.01
