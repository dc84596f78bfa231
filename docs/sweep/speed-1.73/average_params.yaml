# average MTBO: recommendation of study 'average' (reduced scale)
params:
  m: 5
  T: 1.1366846030450566
  delta_opt: 0.09874561633376078
