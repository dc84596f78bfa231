# average MTBO: recommendation of study 'average' (reduced scale)
params:
  m: 5
  T: 1.6501583989752526
  delta_opt: 0.11988633842484371
