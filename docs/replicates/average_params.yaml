# average MTBO: recommendation of study 'average' (reduced scale)
params:
  m: 4
  T: 1.6198102494263182
  delta_opt: 0.08537157192617487
