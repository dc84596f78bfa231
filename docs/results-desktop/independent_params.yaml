# average, independent GPs: recommendation of study 'independent' (paper scale)
params:
  m: 6
  T: 1.0150502356611593
  delta_opt: 0.01
