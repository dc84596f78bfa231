# average, independent GPs: recommendation of study 'independent' (reduced scale)
params:
  m: 4
  T: 1.6647901171925434
  delta_opt: 0.09719181320881413
