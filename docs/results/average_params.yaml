# average MTBO study 'avg', 48 evaluations
params:
  m: 3
  T: 1.6313549485956125
  delta_opt: 0.18697131847163403
