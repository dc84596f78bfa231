# random search: recommendation of study 'random' (reduced scale)
params:
  m: 5
  T: 1.3043469452434053
  delta_opt: 0.10767811811954774
