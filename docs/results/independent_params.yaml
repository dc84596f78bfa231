# average, independent GPs: recommendation of study 'independent' (paper scale)
params:
  m: 5
  T: 1.1741411755500757
  delta_opt: 0.09023766229114193
