# average MTBO: recommendation of study 'average' (reduced scale)
params:
  m: 4
  T: 1.5414891762607776
  delta_opt: 0.15204985199617518
