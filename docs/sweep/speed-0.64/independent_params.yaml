# average, independent GPs: recommendation of study 'independent' (reduced scale)
params:
  m: 4
  T: 1.4415942546203564
  delta_opt: 0.1438957211855287
