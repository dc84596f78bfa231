# average MTBO: recommendation of study 'average' (reduced scale)
params:
  m: 4
  T: 0.9659723369346522
  delta_opt: 0.07672875482315296
