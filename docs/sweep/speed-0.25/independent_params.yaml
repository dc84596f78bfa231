# average, independent GPs: recommendation of study 'independent' (reduced scale)
params:
  m: 4
  T: 1.7069975360715608
  delta_opt: 0.15266877658416336
